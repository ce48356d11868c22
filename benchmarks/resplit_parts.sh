#!/usr/bin/env bash
# Re-split the parts of pack-for-device.sh (.dev/part_*) so that each, carried beside this checkout,
# fits one device call's 64 MiB: the part size is 62 MiB less the checkout's tracked and untracked
# files (and less EXTRA_MIB, default 2, for what call B carries besides: the skeleton, the kernel
# cache, the earlier code). Verifies the joined pack against .dev/SHA256 first.
#   bash benchmarks/resplit_parts.sh        # then: ls -l .dev/part_*
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
tree=$( (git ls-files -z; git ls-files -z --others --exclude-standard) | xargs -0 du -cb 2>/dev/null | tail -1 | cut -f1)
mib=$(( (62 * 1048576 - tree - ${EXTRA_MIB:-2} * 1048576) / 1048576 ))
[ "$mib" -ge 8 ] || { echo "the checkout ($tree bytes) leaves no room for a part" >&2; exit 1; }
cd .dev
cat part_* > pack.tar.xz
sha256sum -c SHA256
rm part_*
split -b "${mib}M" -d pack.tar.xz part_
rm pack.tar.xz
echo "checkout $tree bytes: parts of at most $mib MiB"; ls -l part_*
