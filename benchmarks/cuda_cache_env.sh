# Sourced by gpu_repro.sh and gpu_session.sh: use a kernel cache compiled ahead of time for sm_90
# (benchmarks/cuda_cache.py; carried as .dev/cuda_cache.txz, or copied to /tmp/parts by an earlier
# call) so that the GPU loads the kernel modules instead of compiling them. A module the cache does
# not hold (other code, other scene settings) is compiled as usual and added to it.
#   python benchmarks/cuda_cache.py --scenes g2 --resume --out /tmp/warp_cuda_sm90 --clean --verify
#   tar cJf .dev/cuda_cache.txz -C /tmp/warp_cuda_sm90 .
if [ -z "${WARP_CACHE_PATH:-}" ]; then
  for _c in .dev/cuda_cache.txz /tmp/parts/cuda_cache.txz; do
    if [ -f "$_c" ]; then
      mkdir -p /tmp/warp_cuda && tar xJf "$_c" -C /tmp/warp_cuda && export WARP_CACHE_PATH=/tmp/warp_cuda \
        && echo "kernel cache: $_c unpacked, WARP_CACHE_PATH=$WARP_CACHE_PATH ($(ls /tmp/warp_cuda/*/ | wc -l) modules)"
      break
    fi
  done
  unset _c
fi
