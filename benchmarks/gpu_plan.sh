#!/usr/bin/env bash
# The next GPU session's calls, run on the device machine from the repository root (issue 36, 38;
# benchmarks/RESULTS.md, "the fifth GPU session"). Prepare here first: pack-for-device.sh --h5py,
# bash benchmarks/resplit_parts.sh, cp benchmarks/results/repro/paper_skeleton.tgz .dev/repro_in.tgz,
# the kernel cache (benchmarks/cuda_cache_env.sh says how). The machine's /tmp lives ~30 s between calls.
#   A  (carry .dev/part_00)                       copy the first part to /tmp/parts
#   B  (carry the other parts, .dev/repro_in.tgz, .dev/cuda_cache.txz)  unpack; the slot-storage A/B
#      (rows against columns); the paper-size G-II 12 h with the lens and with the ball
# Rehearsal on the CPU: SPEED_DEVICE=cpu LAYOUT_SIZES=2e4 SPEED_STEPS=5 SPEED_REPEAT=2 LAYOUT_SCENE=g2-small
#   LENS_SCENE=g2-small LENS_SETS='gel.grading="on"' SITE= OUT=/tmp/plan_out bash benchmarks/gpu_plan.sh B  (SITE=: this machine's packages; the carried h5py is for the device's Python 3.12)
#   C  [S] (carry .dev/repro_in.tgz, .dev/cuda_cache.txz: the skeleton, or the done points run again)
#      claims 3, 4, 6, then 5, for S s (default 540); again for the next call
set -u
OUT=${OUT:-gpu_out}; mkdir -p "$OUT" /tmp/parts
case "${1:-}" in
  A) cp .dev/part_0* /tmp/parts/ && ls -la /tmp/parts; nvidia-smi --query-gpu=name,memory.total --format=csv ;;
  B) cp .dev/part_0* /tmp/parts/ 2>/dev/null; ls -la /tmp/parts
     cat /tmp/parts/part_* | xz -d | tar x -C /tmp || exit 1
     export PYTHONPATH=${SITE-/tmp/site} SPEED_DEVICE=${SPEED_DEVICE:-cuda:0}
     (LAYOUT_SIZES=${LAYOUT_SIZES:-1e6} SPEED_STEPS=${SPEED_STEPS:-200} SPEED_REPEAT=${SPEED_REPEAT:-10} OUT=$OUT timeout 210 bash benchmarks/gpu_session.sh layout
      pkill -f gel_throughput; pkill -f step_profile; true)
     cp "$OUT/log.txt" "$OUT/log_layout.txt" 2>/dev/null
     grep -q Traceback "$OUT/log_layout.txt" "$OUT"/layout_profile_columns.txt 2>/dev/null && export WARPFILM_GEL_LAYOUT=rows
     echo "layout for the lens runs: ${WARPFILM_GEL_LAYOUT:-default}"
     OUT=$OUT bash benchmarks/gpu_session.sh lens 175; ls "$OUT" ;;
  C) [ -f .dev/repro_in.tgz ] || { echo "carry .dev/repro_in.tgz (the done points' skeleton)"; exit 2; }
     CLAIMS=3,4,6,5 START_LATE=1 OUT=$OUT bash benchmarks/gpu_repro.sh "${2:-540}" ;;
  *) sed -n 2,13p "$0"; exit 2 ;;
esac
