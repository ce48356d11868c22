#!/usr/bin/env bash
# One GPU session's measurements, in the order they are worth most (each step survives the
# failure of the one before). Run from the repository root on a machine with a CUDA GPU and
# Warp importable; results go to $OUT (or ./gpu_out): log.txt and res.tgz (the JSON files).
#
#   bash benchmarks/gpu_session.sh            # benchmarks (~6 min on an H100/H200)
#   bash benchmarks/gpu_session.sh g2 SECONDS # full-size G-II for SECONDS of stepping, then stop
#                                             # at a checkpoint in /tmp/g2.h5
#   bash benchmarks/gpu_session.sh g2resume SECONDS  # continue it (g2 uses the graded gel: the 12 h run is
#                                             # ~2 min on an H100, projected; uniform, ~22 min: g2rate below)
#   bash benchmarks/gpu_session.sh quick      # graph check, consistency, cell throughput, profiles (~3 min)
#   bash benchmarks/gpu_session.sh diag       # the float32 cells+gel fault diagnosis of 2026-12-13
#   bash benchmarks/gpu_session.sh vert [N] [S] # verticalization of 4 colonies on glass to N cells (≤ S s)
#   bash benchmarks/gpu_session.sh glass [S]  # glass indentation under 1 and 10 kPa gels (≤ S s)
#   bash benchmarks/gpu_session.sh physics [N] [S]  # glass, then vert
#   bash benchmarks/gpu_session.sh speed BASE  # issue 16 (~5-7 min on an H100): gel throughput and
#                                             # step/floor at 1e5-1e7 particles for this checkout and
#                                             # for the baseline copy BASE (a folder holding warpfilm/ and
#                                             # kernels/, e.g. .dev/baseline), each in its own process,
#                                             # and this checkout's scattered layout (A/B)
#   bash benchmarks/gpu_session.sh speedcheck BASE  # graphs on = off bit for bit (g2-small), CPU vs GPU
#                                             # consistency, step profiles (g2-small, G-II at 1/8; ~4-6 min)
#   bash benchmarks/gpu_session.sh layout     # issue 36: slot-major against particle-major storage of the gel's
#                                             # slot arrays, alternated: gel throughput (LAYOUT_SIZES, 1e6) and
#                                             # g2's step profile with every particle stepping (~2-3 min)
#   bash benchmarks/gpu_session.sh speedg2 S  # full-size G-II on this checkout for S s of stepping
#   bash benchmarks/gpu_session.sh speedg2resume S  # continue it; the last call prints the chain:
#                                             # stepping time summed over the calls, ms/step, cells
#   bash benchmarks/gpu_session.sh g2rate S   # ms/step of the paper-size G-II for S s of stepping (SPEED_G2_SETS:
#                                             # overrides, e.g. 'gel.grading="off"' for the uniform baseline)
#   bash benchmarks/gpu_session.sh repro STUDY S [FIELD=V1,V2 ...]  # a study's points (those selected) in
#                                             # this process for at most S s; the workspace, run files cut to
#                                             # cells and frames, comes back as $OUT/ws_STUDY.tgz (benchmarks/pack_workspace.py)
#   bash benchmarks/gpu_session.sh unpack     # unpack the carried .dev/part_* (also those copied to /tmp/parts)
#   bash benchmarks/gpu_session.sh paper BASE [S]  # issue 36: the paper-size G-II 12 h as one run on this checkout and
#                                             # on the baseline copy BASE (each <= S s, default 300), stepping and total
#                                             # time; a step profile (one cell) of each; the new run's 12 h state, cut to
#                                             # its checkpoint, comes back in <= 15 MiB parts (g2late.h5.part_*) for the
#                                             # CPU's late-colony ms/step (benchmarks/gel_active.py --late)
#   bash benchmarks/gpu_session.sh lens [S]   # issue 36: the paper-size G-II 12 h as one run with the lens-shaped fine
#                                             # region and with the ball (LENS_ORDER), each <= S s: stepping, total, cells
#   bash benchmarks/gpu_session.sh lammps     # LAMMPS on all CPU cores (OpenMP) vs warpfilm on the GPU,
#                                             # same network, 1e5 and 1e6 particles (LAMMPS_SIZES, _STEPS)
#   bash benchmarks/gpu_session.sh worlds BASE  # issue 15 (~6-8 min): B = 1 step time of this checkout
#                                             # against BASE (cell_throughput, alternated), then
#                                             # worlds_throughput: colony B = 1..256, g2-small B = 1, 4, 16,
#                                             # each against B separate processes (WORLDS_COLONY, WORLDS_G2,
#                                             # WORLDS_STEPS, WORLDS_PROCS override)
#   Sizes for a rehearsal on the CPU (no GPU needed, seconds): SPEED_DEVICE=cpu SPEED_SIZES="2e4"
#   SPEED_STEPS=5 SPEED_REPEAT=2 SPEED_G2="g2-small" bash benchmarks/gpu_session.sh speed BASE
#
# GPU figures are quoted against a CPU baseline (Warp's CPU device, one thread) measured in the
# same call on the same machine; benchmarks/RESULTS.md records them.
set -u
OUT=${OUT:-gpu_out}
mkdir -p "$OUT" /tmp/res
OUT=$(cd "$OUT" && pwd)  # absolute: some steps run from /tmp
export PYTHONUNBUFFERED=1
log() { echo "=== $(date +%T) $*"; }
. benchmarks/cuda_cache_env.sh  # a carried kernel cache for sm_90, if any
keep() { cp -f benchmarks/results/*.json /tmp/res/ 2>/dev/null; tar czf "$OUT/res.tgz" -C /tmp res; }
py=${PY:-python3}
case $py in */*) py="$(cd "$(dirname "$py")" && pwd)/$(basename "$py")" ;; esac  # the speed modes run some commands from /tmp
BOX8=(--set "box.lo=[-50.0,-50.0,0.0]" --set "box.hi=[50.0,50.0,60.0]" --set 'gel.grading="off"' --set 'gel.active_region="off"' --set 'gel.fine_shape="ball"')  # uniform G-II at 1/8 of its volume

graphs() {
  log "captured graphs on gel scenes (cells and gel neighbour searches in one captured step)"
  timeout 90 $py benchmarks/graph_check.py g2-small --steps 300
}
consistency() {
  log "CPU vs CUDA consistency (float64, float32)"
  timeout 200 $py benchmarks/gpu_consistency.py --device cuda:0 --precisions float64 float32; keep
}
cells() {  # graphs on; "$1" = nograph also measures graphs off
  log "cell throughput: CUDA (graphs on${1:+, off}), CPU baseline"
  $py benchmarks/cell_throughput.py --device cuda:0 --sizes 100 1000 10000 100000 --steps 400 --out benchmarks/results/cell_gpu.json; keep
  [ -n "${1:-}" ] && { $py benchmarks/cell_throughput.py --device cuda:0 --sizes 100 1000 10000 100000 --steps 400 --graph off --out benchmarks/results/cell_gpu_nograph.json; keep; }
  $py benchmarks/cell_throughput.py --device cpu --sizes 1000 10000 --steps 40 --out benchmarks/results/cell_cpu_same_machine.json; keep
}
gel() {
  log "gel throughput and bandwidth floor: CUDA, CPU baseline"
  $py benchmarks/gel_throughput.py --device cuda:0 --sizes 1e4 1e5 1e6 1e7 --steps 200 --out benchmarks/results/gel_gpu.json; keep
  $py benchmarks/gel_throughput.py --device cuda:0 --sizes 1e6 --steps 200 --precision float64 --out benchmarks/results/gel_gpu_f64.json; keep
  $py benchmarks/gel_throughput.py --device cpu --sizes 1e5 --steps 20 --out benchmarks/results/gel_cpu_same_machine.json; keep
}
profiles() {
  log "time per operation of a step: g2-small, and g2 at 1/8 of its volume"
  timeout 40 $py benchmarks/step_profile.py g2-small --device cuda:0 --repeat 50
  timeout 80 $py benchmarks/step_profile.py g2 --device cuda:0 --repeat 20 "${BOX8[@]}"
  keep
}
g2() {  # $1 = run | resume, $2 = seconds of stepping; checkpoint in /tmp/g2.h5, log in $OUT
  log "full-size G-II ($1) on cuda:0, $2 s of stepping"
  if [ "$1" = run ]; then
    $py -m warpfilm run g2 --device cuda:0 --out /tmp/g2.h5 --overwrite --wall-limit "$2" 2>&1 | tr '\r' '\n' > "$OUT/g2_$1.log"
  else
    $py -m warpfilm resume /tmp/g2.h5 --device cuda:0 --wall-limit "$2" 2>&1 | tr '\r' '\n' > "$OUT/g2_$1.log"
  fi
  awk 'NR % 40 == 1 || /done|wall|warpfilm|gel|rror/' "$OUT/g2_$1.log" | tail -40
  $py -c '
import warpfilm as wf
with wf.open_run("/tmp/g2.h5") as r:
    ck = r.checkpoint()
    print("frames", [(f.time, f.count) for f in r.frames], "checkpoint step", ck["ints"]["step"] if ck else None)'
  keep
}
vert() {  # colonies on glass to $1 cells (4 seeds): verticalization on the GPU (docs/model.md §9a)
  log "verticalization on cuda:0, 4 seeds to ${1:-5000} cells"
  timeout "${2:-540}" $py benchmarks/verticalization.py --device cuda:0 --seeds 1 2 3 4 --cells "${1:-5000}" --tag gpu \
    --no-figure --set "box.lo=[-100.0,-100.0,0.0]" --set "box.hi=[100.0,100.0,40.0]" | tail -45
  cp -f benchmarks/results/verticalization_gpu.json "$OUT/" 2>/dev/null
}
glass() {  # g2-small at 1 and 10 kPa, 3 seeds, 5 h: how deep cells press into the glass (docs/model.md §6)
  log "glass indentation under a gel on cuda:0"
  timeout "${1:-240}" $py benchmarks/glass_indentation.py --device cuda:0 --moduli 1000 10000 --seeds 1 2 3 --hours 5
  cp -f benchmarks/results/glass_indentation.json "$OUT/" 2>/dev/null
}
# -- issue 16: speed of the new gel kernels against a baseline copy of the package
SPEED_DEVICE=${SPEED_DEVICE:-cuda:0}
pkg() {  # $1 = tag, $2 = a folder with warpfilm/ and kernels/ [scenarios/]: an importable copy in /tmp/imp_$1
  rm -rf "/tmp/imp_$1" && mkdir -p "/tmp/imp_$1" || return 1
  [ -d "$2/warpfilm" ] && [ -d "$2/kernels" ] || { echo "no warpfilm/ and kernels/ under $2"; return 1; }
  cp -r "$2/warpfilm" "/tmp/imp_$1/" && rm -rf "/tmp/imp_$1/warpfilm/kernels" && cp -r "$2/kernels" "/tmp/imp_$1/warpfilm/kernels"
  if [ -d "$2/scenarios" ]; then cp -r "$2/scenarios" "/tmp/imp_$1/warpfilm/scenarios"; else cp -r scenarios "/tmp/imp_$1/warpfilm/scenarios"; fi
  (cd /tmp && PYTHONPATH="/tmp/imp_$1${PYTHONPATH:+:$PYTHONPATH}" $py -c "import warpfilm, warpfilm.kernels as g; print('$1: warpfilm from', warpfilm.__file__, '- kernels', g.__file__)")
}
# scripts under benchmarks/ see PYTHONPATH before the working directory; "python -m" and "-c" see the
# working directory first, so those run from /tmp (run files and logs are absolute paths)
with() { local tag=$1; shift; PYTHONPATH="/tmp/imp_$tag${PYTHONPATH:+:$PYTHONPATH}" "$@"; }
speed() {  # $1 = baseline folder
  local sizes=${SPEED_SIZES:-1e5 1e6 1e7} steps=${SPEED_STEPS:-200} rep=${SPEED_REPEAT:-20} d=$SPEED_DEVICE
  pkg new . || return 1
  local base=1; pkg base "${1:-.dev/baseline}" || base=
  log "gel throughput and floor, new kernels ($d; sizes $sizes)"
  with new timeout 200 $py benchmarks/gel_throughput.py --device "$d" --sizes $sizes --steps "$steps" --tag new \
    --out benchmarks/results/gel_speed_new.json; keep
  log "gel throughput and floor, new package with the scattered layout (atomics) on $d: the A/B of the layout"
  with new timeout 150 $py benchmarks/gel_throughput.py --device "$d" --sizes ${SPEED_AB_SIZES:-1e6 1e7} --steps "$steps" \
    --layout scatter --tag new-scatter --out benchmarks/results/gel_speed_new_scatter.json; keep
  if [ -n "$base" ]; then
    log "gel throughput and floor, baseline ${1:-.dev/baseline} ($d), its own process"
    with base timeout 200 $py benchmarks/gel_throughput.py --device "$d" --sizes $sizes --steps "$steps" --tag baseline \
      --out benchmarks/results/gel_speed_base.json; keep
  fi
}
layout() {  # issue 36: the gel's slot arrays stored slot-major (columns, coalesced; the CUDA default) against
  # particle-major (rows), same code, alternated: gel throughput at LAYOUT_SIZES, then g2's step profile with
  # every particle stepping (gel.active_region off); results/gel_layout_*.json, $OUT/layout_profile_*.txt
  # LAYOUT_BASE: a folder with an earlier warpfilm/ and kernels/ (the code before the change), run as "base"
  local d=$SPEED_DEVICE sizes=${LAYOUT_SIZES:-1e6} scene=${LAYOUT_SCENE:-g2} tags="rows columns"
  pkg new . || return 1
  [ -n "${LAYOUT_BASE:-}" ] && pkg base "$LAYOUT_BASE" && tags="base rows columns"
  run_as() { if [ "$1" = base ]; then with base "${@:2}"; else WARPFILM_GEL_LAYOUT=$1 with new "${@:2}"; fi; }
  for rep in 1 2; do
    for lay in $tags; do
      log "gel throughput, slot storage $lay ($d; sizes $sizes; repeat $rep)"
      run_as "$lay" timeout 150 $py benchmarks/gel_throughput.py --device "$d" --sizes $sizes \
        --steps "${SPEED_STEPS:-200}" --tag "layout-$lay" --out "benchmarks/results/gel_layout_${lay}_$rep.json"; keep
    done
  done
  for lay in $tags; do
    log "time per operation, $scene with every particle stepping, slot storage $lay"
    run_as "$lay" timeout 200 $py benchmarks/step_profile.py "$scene" --device "$d" \
      --repeat "${SPEED_REPEAT:-20}" --set 'gel.active_region="off"' 2>&1 | tail -45 > "$OUT/layout_profile_$lay.txt"
    grep -E "network_forces|pairs_build|sum" "$OUT/layout_profile_$lay.txt"
  done
}
speedcheck() {  # $1 = baseline folder: bit identity, consistency, step profiles (new; baseline's G-II profile)
  local rep=${SPEED_REPEAT:-20} d=$SPEED_DEVICE
  pkg new . || return 1
  local base=1; pkg base "${1:-.dev/baseline}" || base=
  log "graphs on = graphs off, bit for bit (g2-small, new kernels)"
  with new timeout 120 $py benchmarks/graph_check.py g2-small --device "$d" --steps "${SPEED_GRAPH_STEPS:-300}" --compare
  log "CPU vs $d consistency (float64, float32), new kernels"
  [ "$d" = cpu ] || { with new timeout 150 $py benchmarks/gpu_consistency.py --device "$d" --precisions float64 float32; keep; }
  log "time per operation, new kernels: g2-small, and ${SPEED_G2:-g2 at 1/8 of its volume}"
  with new timeout 40 $py benchmarks/step_profile.py g2-small --device "$d" --repeat "$((rep * 2))"
  if [ -n "${SPEED_G2:-}" ]; then
    with new timeout 80 $py benchmarks/step_profile.py "$SPEED_G2" --device "$d" --repeat "$rep"
  else
    with new timeout 80 $py benchmarks/step_profile.py g2 --device "$d" --repeat "$rep" "${BOX8[@]}"
    [ -n "$base" ] && { log "time per operation, baseline: g2 at 1/8"; with base timeout 80 $py benchmarks/step_profile.py g2 --device "$d" --repeat "$rep" "${BOX8[@]}"; }
  fi
  keep
}
speedg2() {  # $1 = run | resume, $2 = seconds of stepping: G-II on this checkout; the chain's sum at each call
  pkg new . >/dev/null || return 1
  local scene=${SPEED_G2:-g2}
  log "$scene ($1) on $SPEED_DEVICE, new kernels, $2 s of stepping"
  if [ "$1" = run ]; then
    rm -f "$OUT"/speedg2_*.log /tmp/speedg2_chain_*.log
    # SPEED_G2_SETS: extra overrides, e.g. 'gel.grading="on"' (one --set each, space-separated)
    local sets=(); for x in ${SPEED_G2_SETS:-}; do sets+=(--set "$x"); done
    (cd /tmp && with new $py -m warpfilm run "$scene" --device "$SPEED_DEVICE" --out /tmp/g2.h5 --overwrite --wall-limit "$2" "${sets[@]}") 2>&1 | tr '\r' '\n' > "$OUT/speedg2_run.log"
    cp "$OUT/speedg2_run.log" /tmp/speedg2_chain_0.log
  else
    local n; n=$(ls /tmp/speedg2_chain_*.log 2>/dev/null | wc -l)
    (cd /tmp && with new $py -m warpfilm resume /tmp/g2.h5 --device "$SPEED_DEVICE" --wall-limit "$2") 2>&1 | tr '\r' '\n' > "$OUT/speedg2_resume$n.log"
    cp "$OUT/speedg2_resume$n.log" "/tmp/speedg2_chain_$n.log"
  fi
  awk 'NR % 40 == 1 || /done|wall|warpfilm|gel|rror/' "$OUT"/speedg2_*.log | tail -12
  # the chain so far: stepping seconds summed over the calls, steps, ms/step, cells
  $py benchmarks/g2_chain.py $(ls /tmp/speedg2_chain_*.log | sort -t_ -k3 -n) | tee "$OUT/speedg2_chain.txt"
  cp -f /tmp/speedg2_chain_*.log "$OUT/" 2>/dev/null
  keep
}
lammpsrun() {  # issue 16: LAMMPS on every CPU core (OpenMP styles) vs warpfilm on the GPU, same network
  # needs the lammps + mpich wheels on the path (shared/tools/pack-for-device.sh --lammps)
  pkg new . >/dev/null || return 1
  local cores; cores=${LAMMPS_THREADS:-$(nproc)}
  log "LAMMPS, $cores OpenMP threads, vs warpfilm on $SPEED_DEVICE (float32), same network"
  with new timeout 540 $py benchmarks/lammps_baseline.py --device "$SPEED_DEVICE" --precision float32 --omp "$cores" \
    --sizes ${LAMMPS_SIZES:-1e5 1e6} --steps "${LAMMPS_STEPS:-200}" --out benchmarks/results/lammps_gpu_machine.json; keep
}
worlds() {  # $1 = baseline folder (the code before worlds): issue 15
  local d=$SPEED_DEVICE steps=${WORLDS_STEPS:-2000}
  pkg new . >/dev/null || return 1
  local parts=${WORLDS_PARTS:-b1 colony g2}
  local base=1; pkg base "${1:-.dev/preworlds}" >/dev/null || base=
  if [ -n "$base" ] && [[ " $parts " == *" b1 "* ]]; then
    log "one world: cell step time, baseline (before worlds) and this checkout alternated ($d)"
    for i in 1 2; do
      with base timeout 60 $py benchmarks/cell_throughput.py --device "$d" --sizes ${WORLDS_CELLS:-256 2000} --steps "$steps" \
        --out benchmarks/results/worlds_b1_base$i.json | tail -3 | sed 's/^/base /'
      with new timeout 60 $py benchmarks/cell_throughput.py --device "$d" --sizes ${WORLDS_CELLS:-256 2000} --steps "$steps" \
        --out benchmarks/results/worlds_b1_new$i.json | tail -3 | sed 's/^/new  /'
    done
    keep
  fi
  if [[ " $parts " == *" colony "* ]]; then
    log "colony worlds (B = ${WORLDS_COLONY:-1 4 16 64 256}) against B processes on $d"
    with new timeout "${WORLDS_TIMEOUT:-300}" $py benchmarks/worlds_throughput.py --device "$d" --worlds ${WORLDS_COLONY:-1 4 16 64 256} \
      --steps "$steps" --max-procs "${WORLDS_PROCS:-16}" --out benchmarks/results/worlds_colony_gpu.json; keep
  fi
  if [[ " $parts " == *" g2 "* ]]; then
    log "g2-small worlds (B = ${WORLDS_G2:-1 4 16}) against B processes on $d"
    with new timeout "${WORLDS_TIMEOUT:-300}" $py benchmarks/worlds_throughput.py --scene g2-small --device "$d" --worlds ${WORLDS_G2:-1 4 16} \
      --steps "$((steps / 4))" --max-procs "${WORLDS_PROCS:-16}" --out benchmarks/results/worlds_g2_gpu.json; keep
  fi
}
g2rate() {  # $1 = seconds of stepping: ms per step of the paper-size G-II with SPEED_G2_SETS (a baseline in the same call)
  pkg new . >/dev/null || return 1
  local sets=(); for x in ${SPEED_G2_SETS:-}; do sets+=(--set "$x"); done
  log "${SPEED_G2:-g2} ${SPEED_G2_SETS:-} on $SPEED_DEVICE for $1 s of stepping (rate only)"
  (cd /tmp && with new $py -m warpfilm run "${SPEED_G2:-g2}" --device "$SPEED_DEVICE" --out /tmp/g2rate.h5 --overwrite \
    --wall-limit "$1" --progress-every 20 "${sets[@]}") 2>&1 | tr '\r' '\n' > "$OUT/g2rate.log"
  grep -v "^  \[" "$OUT/g2rate.log" | tail -5
  $py benchmarks/g2_chain.py "$OUT/g2rate.log" | tee "$OUT/g2rate_chain.txt"
}
repro() {  # $1 = study, $2 = seconds at most, rest = --only selectors: its points in this process (no Dask)
  pkg new . >/dev/null || return 1
  local study=$1 secs=$2; shift 2
  local only=(); for x in "$@"; do only+=(--only "$x"); done
  log "study $study in this process on $SPEED_DEVICE for at most $secs s (${*:-every point})"
  # SIGTERM at the limit: the running point stops at a checkpoint (resumed by the next call on a warm machine)
  (cd /tmp && with new timeout -k 30 "$secs" $py -m warpfilm study "$study" --out "/tmp/ws/$study" --in-process \
    --device "$SPEED_DEVICE" "${only[@]}") 2>&1 | tee "$OUT/repro_$study.log" | grep -v "^  \[" | tail -20
  grep "^  \[" "$OUT/repro_$study.log" | tail -12
  $py benchmarks/pack_workspace.py "/tmp/ws/$study" "$OUT/ws_$study.tgz"
}
paper() {  # $1 = baseline folder, $2 = seconds at most per run: issue 36's paper-size G-II on the GPU
  # PAPER_PARTS (default "new base"): which halves run in this call (a call of ~10 min holds one or both)
  local secs=${2:-300} scene=${PAPER_SCENE:-g2} parts=${PAPER_PARTS:-new base}  # PAPER_SCENE=g2-small rehearses it on the CPU
  local t0
  pkg new . >/dev/null || return 1
  local base=1; pkg base "${1:-.dev/baseline}" >/dev/null || base=
  if [[ " $parts " == *" new "* ]]; then
    log "step profile (one cell), new"
    with new timeout 150 $py benchmarks/step_profile.py "$scene" --device "$SPEED_DEVICE" --repeat 20 2>&1 | tail -45 > "$OUT/paper_profile_new.txt"
    tail -4 "$OUT/paper_profile_new.txt"
    log "paper-size G-II 12 h, new, one run (<= $secs s)"
    t0=$(date +%s%N)
    (cd /tmp && with new $py -m warpfilm run "$scene" --device "$SPEED_DEVICE" --out /tmp/g2new.h5 --overwrite \
      --wall-limit "$secs" --progress-every 20) 2>&1 | tr '\r' '\n' > "$OUT/paper_new.log"
    echo "total $(( ($(date +%s%N) - t0) / 1000000 )) ms (process start to exit)" | tee -a "$OUT/paper_new.log"
    grep -v "^  \[" "$OUT/paper_new.log" | tail -14
    log "the new run's last state, cut to its checkpoint"
    with new $py benchmarks/checkpoint_only.py /tmp/g2new.h5 /tmp/g2late.h5 && (cd /tmp && split -b 15M -d g2late.h5 "$OUT/g2late.h5.part_")
  fi
  if [ -n "$base" ] && [[ " $parts " == *" base "* ]]; then
    log "paper-size G-II 12 h, baseline, one run (<= $secs s)"
    t0=$(date +%s%N)
    (cd /tmp && with base $py -m warpfilm run "$scene" --device "$SPEED_DEVICE" --out /tmp/g2base.h5 --overwrite \
      --wall-limit "$secs" --progress-every 20) 2>&1 | tr '\r' '\n' > "$OUT/paper_base.log"
    echo "total $(( ($(date +%s%N) - t0) / 1000000 )) ms (process start to exit)" | tee -a "$OUT/paper_base.log"
    grep -v "^  \[" "$OUT/paper_base.log" | tail -6
    log "step profile (one cell), baseline"
    with base timeout 150 $py benchmarks/step_profile.py "$scene" --device "$SPEED_DEVICE" --repeat 20 2>&1 | tail -45 > "$OUT/paper_profile_base.txt"
    tail -4 "$OUT/paper_profile_base.txt"
  fi
  ls -la "$OUT"
  local logs; logs=$(cd "$OUT" && ls paper_*.log paper_*.txt 2>/dev/null)
  [ -n "$logs" ] && tar czf "$OUT/paper_logs.tgz" -C "$OUT" $logs && (cd "$OUT" && rm -f $logs)
}
lens() {  # $1 = seconds at most per run: issue 36's lens-shaped fine region against the ball, the paper-size
  # G-II 12 h as one run each on this checkout (LENS_ORDER, default "lens ball"; LENS_SCENE=g2-small
  # LENS_SETS='gel.grading="on"' rehearses it on the CPU)
  local secs=${1:-300} scene=${LENS_SCENE:-g2} t0 shape
  pkg new . >/dev/null || return 1
  for shape in ${LENS_ORDER:-lens ball}; do
    log "paper-size G-II 12 h, fine region $shape, one run (<= $secs s)"
    t0=$(date +%s%N)
    (cd /tmp && with new $py -m warpfilm run "$scene" --device "$SPEED_DEVICE" --out "/tmp/g2$shape.h5" --overwrite \
      --set "gel.fine_shape=\"$shape\"" ${LENS_SETS:+--set "$LENS_SETS"} --wall-limit "$secs" --progress-every 20) 2>&1 | tr '\r' '\n' > "$OUT/lens_$shape.log"
    echo "total $(( ($(date +%s%N) - t0) / 1000000 )) ms (process start to exit)" | tee -a "$OUT/lens_$shape.log"
    grep -v "^  \[" "$OUT/lens_$shape.log" | tail -8
  done
}
unpack() {  # the carried parts of shared/tools/pack-for-device.sh (copied to /tmp/parts by earlier calls)
  mkdir -p /tmp/parts; cp -f .dev/part_* /tmp/parts/ 2>/dev/null
  ls -la /tmp/parts
  cat /tmp/parts/part_* | xz -d | tar x -C /tmp && echo "unpacked into /tmp/site"
}
diag() {  # the float32 cells+gel fault diagnosis of 2026-12-13 (HashGrid code)
  log "step_check g2-small float32"
  timeout 70 $py benchmarks/step_check.py g2-small --steps 3 2>&1 | grep -v release_now | head -12
  log "compute-sanitizer memcheck, float32"
  timeout 70 compute-sanitizer --tool memcheck --print-limit 2 $py benchmarks/step_check.py g2-small --steps 1 2>&1 | grep -v release_now | head -45
}

{
  log "device"
  nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv
  nproc; $py -c "import warp as wp; wp.init(); print(wp.__version__, wp.get_cuda_devices())"
  case "${1:-bench}" in
    g2) g2 run "${2:-300}" ;;
    g2resume) g2 resume "${2:-300}" ;;
    g2rate) g2rate "${2:-120}" ;;
    unpack) unpack ;;
    diag) diag ;;
    vert) vert "${2:-5000}" "${3:-540}" ;;
    glass) glass "${2:-240}" ;;
    physics) glass 150; vert "${2:-5000}" "${3:-380}" ;;
    speed) speed "${2:-.dev/baseline}" ;;
    speedcheck) speedcheck "${2:-.dev/baseline}" ;;
    layout) layout ;;
    speedg2) speedg2 run "${2:-480}" ;;
    speedg2resume) speedg2 resume "${2:-480}" ;;
    lammps) lammpsrun ;;
    repro) shift; repro "$@" ;;
    paper) paper "${2:-.dev/baseline}" "${3:-300}" ;;
    lens) lens "${2:-300}" ;;
    worlds) worlds "${2:-.dev/preworlds}" ;;
    quick) graphs; consistency; cells; profiles ;;
    bench) graphs; consistency; cells nograph; gel; profiles ;;
    *) echo "unknown mode $1 (bench, quick, g2 S, g2resume S, diag, vert N S, glass S, physics N S, speed BASE, speedcheck BASE, speedg2 S, speedg2resume S, lammps, worlds BASE)"; exit 2 ;;
  esac
  log "end"
} 2>&1 | tee "$OUT/log.txt"
