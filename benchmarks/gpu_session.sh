#!/usr/bin/env bash
# One GPU session's measurements, in the order they are worth most (each step survives the
# failure of the one before). Run from the repository root on a machine with a CUDA GPU and
# Warp importable; results go to $OUT (or ./gpu_out): log.txt and res.tgz (the JSON files).
#
#   bash benchmarks/gpu_session.sh            # benchmarks (~6 min on an H100/H200)
#   bash benchmarks/gpu_session.sh g2 SECONDS # full-size G-II for SECONDS of stepping, then stop
#                                             # at a checkpoint in /tmp/g2.h5
#   bash benchmarks/gpu_session.sh g2resume SECONDS  # continue it (the 12 h run is ~21 min on an
#                                             # H200: one g2 call and two g2resume calls of 500 s)
#   bash benchmarks/gpu_session.sh first S    # graph check, then G-II for S s with the consistency beside
#   bash benchmarks/gpu_session.sh second S   # cell throughput, profiles, then G-II resumed for S s
#   bash benchmarks/gpu_session.sh quick      # graph check, consistency, cell throughput, profiles (~4 min)
#   bash benchmarks/gpu_session.sh diag       # the float32 cells+gel fault diagnosis of 2026-12-13
#
# GPU figures are quoted against a CPU baseline (Warp's CPU device, one thread) measured in the
# same call on the same machine; benchmarks/RESULTS.md records them.
set -u
OUT=${OUT:-gpu_out}
mkdir -p "$OUT" /tmp/res
export PYTHONUNBUFFERED=1
log() { echo "=== $(date +%T) $*"; }
keep() { cp -f benchmarks/results/*.json /tmp/res/ 2>/dev/null; tar czf "$OUT/res.tgz" -C /tmp res; }
py=python3
{
  log "device"
  nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv
  nproc; $py -c "import warp as wp; wp.init(); print(wp.__version__, wp.get_cuda_devices())"
  if [ "${1:-bench}" = "g2" ]; then
    log "full-size G-II on cuda:0, ${2:-300} s of stepping"
    $py -m warpfilm run g2 --device cuda:0 --out /tmp/g2.h5 --overwrite --wall-limit "${2:-300}" 2>&1 | tr '\r' '\n' | awk 'NR % 20 == 1 || /done|wall|warpfilm|gel/'
    $py - <<'EOF'
import json, warpfilm as wf
with wf.open_run("/tmp/g2.h5") as r:
    ck = r.checkpoint()
    print("frames", [(f.time, f.count) for f in r.frames], "checkpoint step", ck["ints"]["step"] if ck else None)
EOF
    keep; exit 0
  fi
  if [ "${1:-bench}" = "diag" ]; then
    # which operation faults in float32 cells+gel on CUDA, then the full-size G-II in float64
    F64='numerics.precision="float64"'
    log "step_check g2-small float32"
    timeout 70 $py benchmarks/step_check.py g2-small --steps 3 2>&1 | grep -v release_now | head -12
    log "compute-sanitizer memcheck, float32"
    timeout 70 compute-sanitizer --tool memcheck --print-limit 2 $py benchmarks/step_check.py g2-small --steps 1 2>&1 | grep -v release_now | head -45
    log "full-size G-II, float64, ${2:-100} s of stepping"
    timeout 200 $py -m warpfilm run g2 --device cuda:0 --out /tmp/g2.h5 --overwrite --wall-limit "${2:-100}" --set "$F64" 2>&1 | tr '\r' '\n' | awk 'NR % 10 == 1 || /done|wall|warpfilm|gel|rror/' | grep -v release_now | head -40
    log "step profile g2-small, float64"
    timeout 40 $py benchmarks/step_profile.py g2-small --device cuda:0 --repeat 50 --set "$F64" 2>&1 | grep -v release_now | head -24
    keep; log "end"; exit 0
  fi
  if [ "${1:-bench}" = "g2resume" ]; then
    log "full-size G-II resumed on cuda:0, ${2:-300} s of stepping"
    $py -m warpfilm resume /tmp/g2.h5 --device cuda:0 --wall-limit "${2:-300}" 2>&1 | tr '\r' '\n' | awk 'NR % 20 == 1 || /done|wall|warpfilm|gel/'
    keep; exit 0
  fi
  if [ "${1:-bench}" = "first" ]; then
    # one call: the graph check, then the full-size G-II for SECONDS of stepping with the
    # consistency check beside it on the host (its GPU share is a 60-cell colony and a
    # 1 296-particle gel: negligible against 6·10⁶ gel particles)
    log "captured graphs on g2-small"
    timeout 90 $py benchmarks/graph_check.py g2-small --steps 300 || { keep; exit 1; }
    log "full-size G-II on cuda:0, ${2:-300} s of stepping (log: g2.log), consistency beside it"
    ( $py -m warpfilm run g2 --device cuda:0 --out /tmp/g2.h5 --overwrite --wall-limit "${2:-300}" 2>&1 | tr '\r' '\n' > "$OUT/g2.log" ) &
    timeout 200 $py benchmarks/gpu_consistency.py --device cuda:0 --precisions float64 float32; keep
    wait
    awk 'NR % 40 == 1 || /done|wall|warpfilm|gel|rror/' "$OUT/g2.log" | tail -40
    keep; log "end"; exit 0
  fi
  if [ "${1:-bench}" = "second" ]; then
    log "cell throughput: CUDA graphs on, CPU baseline"
    timeout 80 $py benchmarks/cell_throughput.py --device cuda:0 --sizes 100 1000 10000 100000 --steps 400 --out benchmarks/results/cell_gpu.json; keep
    timeout 60 $py benchmarks/cell_throughput.py --device cpu --sizes 1000 10000 --steps 40 --out benchmarks/results/cell_cpu_same_machine.json; keep
    log "time per operation of a step: g2-small, and g2 at 1/8 of its volume"
    timeout 40 $py benchmarks/step_profile.py g2-small --device cuda:0 --repeat 50
    timeout 80 $py benchmarks/step_profile.py g2 --device cuda:0 --repeat 20 --set "box.lo=[-50.0,-50.0,0.0]" --set "box.hi=[50.0,50.0,60.0]"
    keep
    log "full-size G-II resumed on cuda:0, ${2:-300} s of stepping"
    $py -m warpfilm resume /tmp/g2.h5 --device cuda:0 --wall-limit "${2:-300}" 2>&1 | tr '\r' '\n' > "$OUT/g2resume.log"
    awk 'NR % 40 == 1 || /done|wall|warpfilm|gel|rror/' "$OUT/g2resume.log" | tail -40
    $py - <<'EOF2'
import warpfilm as wf
with wf.open_run("/tmp/g2.h5") as r:
    ck = r.checkpoint()
    print("frames", [(f.time, f.count) for f in r.frames], "checkpoint step", ck["ints"]["step"] if ck else None)
EOF2
    keep; log "end"; exit 0
  fi
  if [ "${1:-bench}" = "quick" ]; then
    # the cell-list code's checks and the figures it changes (the gel-only step is unchanged
    # since the full bench of 2026-12-13, so its throughput is not re-measured here)
    log "captured graphs on g2-small"
    timeout 90 $py benchmarks/graph_check.py g2-small --steps 300
    log "CPU vs CUDA consistency (float64, float32)"
    timeout 200 $py benchmarks/gpu_consistency.py --device cuda:0 --precisions float64 float32; keep
    log "cell throughput: CUDA graphs on, CPU baseline"
    timeout 80 $py benchmarks/cell_throughput.py --device cuda:0 --sizes 100 1000 10000 100000 --steps 400 --out benchmarks/results/cell_gpu.json; keep
    timeout 60 $py benchmarks/cell_throughput.py --device cpu --sizes 1000 10000 --steps 40 --out benchmarks/results/cell_cpu_same_machine.json; keep
    log "time per operation of a step: g2-small, and g2 at 1/8 of its volume"
    timeout 40 $py benchmarks/step_profile.py g2-small --device cuda:0 --repeat 50
    timeout 80 $py benchmarks/step_profile.py g2 --device cuda:0 --repeat 20 --set "box.lo=[-50.0,-50.0,0.0]" --set "box.hi=[50.0,50.0,60.0]"
    keep; log "end"; exit 0
  fi
  log "captured graphs on gel scenes (the fault fixed blind on 2026-12-13 would show here)"
  timeout 90 $py benchmarks/graph_check.py g2-small --steps 300
  timeout 90 $py benchmarks/graph_check.py g2 --steps 200 --set "box.lo=[-30.0,-30.0,0.0]" --set "box.hi=[30.0,30.0,30.0]"
  log "CPU vs CUDA consistency (float64, float32)"
  $py benchmarks/gpu_consistency.py --device cuda:0 --precisions float64 float32; keep
  log "cell throughput: CUDA graphs on, graphs off, CPU baseline"
  $py benchmarks/cell_throughput.py --device cuda:0 --sizes 100 1000 10000 100000 --steps 400 --out benchmarks/results/cell_gpu.json; keep
  $py benchmarks/cell_throughput.py --device cuda:0 --sizes 100 1000 10000 100000 --steps 400 --graph off --out benchmarks/results/cell_gpu_nograph.json; keep
  $py benchmarks/cell_throughput.py --device cpu --sizes 1000 10000 --steps 40 --out benchmarks/results/cell_cpu_same_machine.json; keep
  log "gel throughput and bandwidth floor: CUDA, CPU baseline"
  $py benchmarks/gel_throughput.py --device cuda:0 --sizes 1e4 1e5 1e6 1e7 --steps 200 --out benchmarks/results/gel_gpu.json; keep
  $py benchmarks/gel_throughput.py --device cuda:0 --sizes 1e6 --steps 200 --precision float64 --out benchmarks/results/gel_gpu_f64.json; keep
  $py benchmarks/gel_throughput.py --device cpu --sizes 1e5 --steps 20 --out benchmarks/results/gel_cpu_same_machine.json; keep
  log "time per operation of a step: g2-small, and g2 at 1/8 of its volume"
  $py benchmarks/step_profile.py g2-small --device cuda:0 --repeat 50
  $py benchmarks/step_profile.py g2 --device cuda:0 --repeat 20 --set "box.lo=[-50.0,-50.0,0.0]" --set "box.hi=[50.0,50.0,60.0]"
  keep
  log "end"
} 2>&1 | tee "$OUT/log.txt"
