#!/usr/bin/env bash
# The GPU session of the reproduction (issue 38): `warpfilm reproduce` for a wall-clock budget,
# then the workspace packed small into $OUT (files <= 15 MiB, <= 56 MiB in all: what a device
# call brings back). Run from the repository root, with Warp importable (benchmarks/gpu_session.sh
# `unpack` puts the carried site into /tmp/site; this script adds it to PYTHONPATH when there) and
# the package copied as gpu_session.sh's `pkg` does (warpfilm/ with kernels/ and scenarios/).
#
#   bash benchmarks/gpu_repro.sh SECONDS            # claim 2 at paper size on cuda:0 for SECONDS
#   CLAIMS=3,4,6 bash benchmarks/gpu_repro.sh 1500  # the next claims
#
# Environment: CLAIMS (default 2), SIZE (paper), DEVICE (cuda:0; "cuda" = one process per GPU),
# WS (/tmp/repro: the workspace on the device), OUT (gpu_out), PY (python3), IN (default
# .dev/repro_in*.tgz: archives merged into WS first — `warpfilm reproduce --pack F --skeleton`
# of the local workspace, so that points done earlier are skipped), START_LATE=1 (start a point
# even when its estimate exceeds the time left; the limit then stops it at a checkpoint).
# What comes back: $OUT/repro_log.txt (plan, progress, packing) and $OUT/repro.tgz (+ repro.2.tgz ...);
# locally: warpfilm reproduce --unpack gpu_out/repro*.tgz --out repro
#
# Rehearsal on the CPU (seconds; no GPU): DEVICE=cpu SIZE=medium START_LATE=1 OUT=/tmp/gpu_out \
#   WS=/tmp/repro_rehearsal bash benchmarks/gpu_repro.sh 20
set -u
secs=${1:?usage: gpu_repro.sh SECONDS}
OUT=${OUT:-gpu_out}
CLAIMS=${CLAIMS:-2}
SIZE=${SIZE:-paper}
DEVICE=${DEVICE:-cuda:0}
WS=${WS:-/tmp/repro}
py=${PY:-python3}
case $py in */*) py="$(cd "$(dirname "$py")" && pwd)/$(basename "$py")" ;; esac
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
export PYTHONUNBUFFERED=1
[ -d /tmp/site ] && export PYTHONPATH="/tmp/site${PYTHONPATH:+:$PYTHONPATH}"
log() { echo "=== $(date +%T) $*"; }
. benchmarks/cuda_cache_env.sh  # a carried kernel cache for sm_90, if any

# an importable copy of this checkout (as gpu_session.sh pkg): warpfilm/ with kernels/ and scenarios/
imp=/tmp/imp_repro
rm -rf "$imp" && mkdir -p "$imp" && cp -r warpfilm "$imp/" && rm -rf "$imp/warpfilm/kernels" \
  && cp -r kernels "$imp/warpfilm/kernels" && rm -rf "$imp/warpfilm/scenarios" && cp -r scenarios "$imp/warpfilm/scenarios" \
  || { echo "gpu_repro.sh: cannot copy the package (run from the repository root)"; exit 2; }
wf() { (cd /tmp && PYTHONPATH="$imp${PYTHONPATH:+:$PYTHONPATH}" "$py" -m warpfilm "$@"); }
late=(); [ "${START_LATE:-}" = 1 ] && late=(--start-late)

{
  log "device"
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv 2>/dev/null || echo "no nvidia-smi"
  (cd /tmp && PYTHONPATH="$imp${PYTHONPATH:+:$PYTHONPATH}" "$py" -c "import warp as wp, warpfilm; wp.init(); print('warp', wp.__version__, wp.get_cuda_devices(), 'warpfilm from', warpfilm.__file__)")
  shopt -s nullglob
  ins=(${IN:-.dev/repro_in*.tgz})
  if [ ${#ins[@]} -gt 0 ]; then
    log "merge ${ins[*]} into $WS"
    abs=(); for f in "${ins[@]}"; do abs+=("$(cd "$(dirname "$f")" && pwd)/$(basename "$f")"); done
    wf reproduce --unpack "${abs[@]}" --out "$WS"
  fi
  log "plan: claims $CLAIMS, size $SIZE, device $DEVICE, wall limit $secs s"
  wf reproduce --plan --claims "$CLAIMS" --size "$SIZE" --device "$DEVICE" --out "$WS" --wall-limit "$secs" | tail -40
  log "run"
  t0=$(date +%s)
  # the wall limit stops the call cleanly; the outer timeout only guards against a hang
  (cd /tmp && PYTHONPATH="$imp${PYTHONPATH:+:$PYTHONPATH}" timeout -k 30 "$((${secs%.*} + 300))" "$py" -m warpfilm \
    reproduce --claims "$CLAIMS" --size "$SIZE" --device "$DEVICE" --out "$WS" --wall-limit "$secs" "${late[@]}") 2>&1
  echo "reproduce exit status ${PIPESTATUS[0]} after $(( $(date +%s) - t0 )) s"
  log "per point: wall and stepping seconds"
  "$py" - "$WS" <<'EOF'
import json, sys
from pathlib import Path
for s in sorted(Path(sys.argv[1]).glob("points/*/status.json")):
    d = json.loads(s.read_text())
    print(f"  {s.parent.name} {d.get('state'):11s} wall {d.get('wall_s', float('nan')):8.1f} s  stepping "
          f"{d.get('stepping_s') or float('nan'):8.1f} s  steps {d.get('steps')}  cells {d.get('cells')}  {d.get('device')}")
EOF
  log "pack into $OUT"
  rm -f "$OUT"/repro*.tgz
  wf reproduce --pack "$OUT/repro.tgz" --out "$WS" --part-mib 15 --max-mib 56
  ls -la "$OUT"
  log "end"
} 2>&1 | tee "$OUT/repro_log.txt"
