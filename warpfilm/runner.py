"""Starting and resuming runs: a scene, a device, a run file (what ``warpfilm run/resume`` do).

One path for one world and many: ``build`` makes the model and simulation of one scene or of
several (a batch of worlds, ``warpfilm.worlds``), ``start``/``resume`` take one scene / run file
or lists of them, and every run steps through the one loop ``warpfilm.driver.drive``, writing
one ordinary run file per world.

A run holds the writer lock ``RUN.h5.lock`` (``lock.WriterLock``) of each of its files from
before the scene is built until the file is closed, so a second ``run``/``resume`` on a file that a live process writes
is refused. ``estimate_wall`` gives a scene's expected wall time per device from this machine's
calibrated rates (``warpfilm.calibration``) where there are any, else from the measured rates of
``benchmarks/RESULTS.md`` (another machine's, labelled so); a fresh run's summary prints it beside
the time the run took. A scene whose CPU estimate exceeds ``CPU_CONFIRM_S`` runs on
a machine without a GPU only with an explicit ``device="cpu"``.
"""
from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from .driver import drive, end_step
from .grading import FineRegion, fine_height, fine_radius, seed_ball
from .io import RunWriter, open_run, prepare_resume
from .lock import WriterLock
from .model import Model
from .params import ParameterError
from .simulation import Simulation
from .worlds import build_gels, check_batch, world_model

#: exit status of a run stopped at its ``--wall-limit`` (checkpoint written; resume continues);
#: 75 is EX_TEMPFAIL of sysexits.h, "try again later". A signal N gives 128 + N.
EXIT_WALL_LIMIT = 75
#: a scene estimated to take longer than this on the CPU needs ``--device cpu`` spelt out
CPU_CONFIRM_S = 3600.0
#: seconds between progress lines when the progress stream is not a terminal
PROGRESS_INTERVAL = 30.0

#: measured rates behind ``estimate_wall``, each with its place in benchmarks/RESULTS.md
RATES = {
    "cpu": {
        "what": "Warp's CPU device, one thread of the 2-core Xeon development machine",
        # gel step: particle-steps/s, §Gel step throughput (2.21/2.20/2.12·10⁶ at 10⁴/10⁵/10⁶ particles;
        # the full-size G-II on the CPU measured ~3 s per step for 6.26·10⁶, §Full-size G-II started on the CPU)
        "gel_rate": 2.12e6,
        # cell model: cell-steps/s averaged over the default colony's growth (1 → 256 cells, cell lists), §Cell model
        "cell_rate": 5.2e5,
        # gel build [particles, s]: §Gel step throughput (build column) and §Full-size G-II started on the CPU (~19 min)
        "build": ((9236, 0.34), (96456, 3.89), (983549, 69.3), (6262334, 1140.0)),
        # numerics.scheme = "global": its conjugate-gradient solve adds a roughly fixed cost per step
        # (the launches of its iterations), §Globally implicit step: the 7 h colony alone 2.19 ms per step
        # at 12 s against block's 0.14 ms at 0.36 s (+2.05 ms); 1 -> 5000 cells 4.6 against 1.9 ms (+2.7 ms),
        # §CellModeller — on a GPU it has not been measured, so the GPU estimate has no such term
        "global_step_overhead": 2.3e-3,
        # a graded network's build per particle: the paper-size G-II's 489 271 particles in 160 s of CPU
        # time (250 s wall beside other jobs), §The graded gel, second session — 1.8x the uniform
        # build's 1140 s / 6.26·10⁶ per particle (its packing reaches over the local spacing)
        "build_graded_per_particle": 160.0 / 489271,
    },
    "cuda": {
        "what": "one NVIDIA H100, captured CUDA graphs",
        # full-size G-II: 11.3 ms per step with 6 262 334 particles and 1-10 cells, §Full-size G-II on one GPU
        "gel_rate": 6262334 / 11.3e-3,
        # smallest gel step: g2-small (40 021 particles), sum of the operations, §Time per operation of a step
        "gel_floor": 0.553e-3,
        # cell model step [cells, s] on the H100, §The cell-list code on an H100
        "cells": ((100, 0.120e-3), (1000, 0.297e-3), (10000, 1.36e-3), (100000, 10.7e-3)),
        # start-up, gel build, first frame and final checkpoint of the full-size G-II: 50.6 s
        "startup_per_particle": 50.6 / 6262334,
    },
}
#: the label of an estimate from ``RATES``: another machine's rates
REFERENCE_NOTE = " — not this machine (measure it: warpfilm run SCENE --check --calibrate)"
RATES_SOURCE = ("benchmarks/RESULTS.md (CPU: 2-core Xeon, Warp CPU device, one thread; GPU: one NVIDIA H100, "
                "full-size G-II 11.3 ms/step); frames, checkpoints and first-use kernel compilation not included")


def default_device():
    import warp as wp

    return "cuda:0" if wp.is_cuda_available() else "cpu"


def _loglog(table, x):
    """Piecewise power law through (x, y) points, extrapolated with the end slopes."""
    xs = np.log([p[0] for p in table])
    ys = np.log([p[1] for p in table])
    lx = math.log(max(x, 1e-30))
    if lx <= xs[0]:
        k = 0
    elif lx >= xs[-1]:
        k = len(xs) - 2
    else:
        k = np.searchsorted(xs, lx) - 1
    s = (ys[k + 1] - ys[k]) / (xs[k + 1] - xs[k])
    return float(math.exp(ys[k] + s * (lx - xs[k])))


@functools.lru_cache(maxsize=None)
def _cuda_here() -> bool:
    try:
        import warp as wp

        return bool(wp.is_cuda_available())
    except Exception:  # noqa: BLE001 (no driver)
        return False


def measured_rates(kind: str):
    """This machine's calibrated rates for ``kind`` ("cpu" or "cuda": cuda:0), cached by
    ``warpfilm.calibration`` for this host, CPU, device and commit; None when there are none."""
    from . import calibration

    if kind == "cuda" and not _cuda_here():
        return None
    return calibration.load("cpu" if kind == "cpu" else "cuda:0")


def _calibrated(rates, n, m, m_step, graded, scheme, ref_build):
    """(build_s, step_s, what) from a calibration (``warpfilm.calibration``): a step costs the
    scene's per-step overhead (with a gel: the gel scenes') + n·t_cell + m_step·t_particle, with
    ``m`` the gel's particles and ``m_step`` those a step works on (the active region's, along
    the run like ``n``)."""
    from .calibration import machine_label

    c, g = rates["cells"], rates["gel"]
    step = (g["t_step"] if m else c["t_step"]) + n * c["t_cell"] + m_step * g["t_particle"]
    step_s = float(np.mean(step))
    if scheme == "global":
        step_s += RATES["cpu"]["global_step_overhead"]  # not calibrated: the reference machine's
    build = g["build_scale"] * (RATES["cpu"]["build_graded_per_particle"] * m if graded else ref_build) if m else 0.0
    what = f"measured on this machine ({machine_label(rates['identity'])}, {rates['measured']})"
    return build, step_s, what


def estimate_wall(scene, settings: dict | None = None, rates="auto") -> dict:
    """Expected wall time of ``scene`` per device kind: from this machine's calibrated rates
    (``warpfilm.calibration``, ``warpfilm run --check --calibrate``) where there are any, else from
    the reference machines' measured rates in ``RATES`` (benchmarks/RESULTS.md), labelled so.
    ``rates``: "auto" (the cache), or {"cpu": calibration or None, "cuda": ...}. The colony grows
    as n₀·2^(t/t_double) up to ``stop_count``; the gel particle count is
    ``gel.estimate_particles``, of which a step works on the active region's (``gel.active_particles_along``;
    "particles_stepped_mean" over the run). Returns {"steps", "particles", "cells_end", "cpu": {...},
    "cuda": {...}} with per device "build_s", "step_s" (mean), "total_s", "what" (where the
    rates come from) and "source" ("this machine" or "reference")."""
    from .gel import active_particles_along, estimate_particles
    from .model import stability_estimate

    settings = settings or scene.settings()
    params = scene.params
    dt = stability_estimate(params, frozenset(scene.effects)).dt
    td = params.cell.doubling_time
    n0 = max(1, int(np.asarray(scene.seeds["position"]).reshape(-1, 3).shape[0]))
    stop = settings.get("stop_count") or 0
    t_end = float(settings["duration"])
    if "growth" in scene.effects and stop and stop > n0:
        t_end = min(t_end, td * math.log2(stop / n0))
    steps = int(math.ceil(t_end / dt - 1e-9))
    shim = SimpleNamespace(params=params, box=scene.box, has=lambda e: e in scene.effects)
    m = estimate_particles(shim, scene_region(scene)) if "gel" in scene.effects else 0.0
    # cells along the run, sampled in time
    t = np.linspace(0.0, t_end, 257)
    n = n0 * np.exp2(t / td) if "growth" in scene.effects else np.full_like(t, n0)
    if stop:
        n = np.minimum(n, stop)
    out = {"steps": steps, "particles": m, "cells_end": float(n[-1]), "dt": dt}
    graded = "gel" in scene.effects and params.gel.grading == "on"
    m_step = active_particles_along(shim, scene_region(scene), seed_ball(scene.seeds["position"])[1], n, m) if graded and params.gel.active_region == "on" else np.full_like(t, m)
    out["particles_stepped_mean"] = float(np.mean(m_step))
    m_step = m_step * params.gel.sweeps  # gel.sweeps: the gel's work n times a step
    here = {k: measured_rates(k) for k in ("cpu", "cuda")} if rates == "auto" else dict(rates or {})
    c = RATES["cpu"]
    cpu_step = np.mean(n / c["cell_rate"] + m_step / c["gel_rate"])
    if params.numerics.scheme == "global" and "growth" in scene.effects:
        cpu_step += c["global_step_overhead"]
    cpu_build = (c["build_graded_per_particle"] * m if graded else _loglog(c["build"], m)) if m else 0.0
    cpu_what, src = c["what"] + REFERENCE_NOTE, "reference"
    if here.get("cpu"):
        cpu_build, cpu_step, cpu_what = _calibrated(here["cpu"], n, m, m_step, graded, params.numerics.scheme,
                                                    _loglog(c["build"], m) if m else 0.0)
        src = "this machine"
    out["cpu"] = {"build_s": cpu_build, "step_s": float(cpu_step), "total_s": cpu_build + steps * float(cpu_step),
                  "what": cpu_what, "source": src}
    g = RATES["cuda"]
    cells = np.array([_loglog(g["cells"], max(v, g["cells"][0][0])) for v in n])
    gel = np.maximum(g["gel_floor"], m_step / g["gel_rate"]) if m else 0.0
    gpu_step = float(np.mean(cells + gel)) if m else float(np.mean(cells))
    # graded: not measured on a GPU; the uniform start-up per particle times the CPU's graded/uniform ratio
    uniform_per_particle = c["build"][-1][1] / c["build"][-1][0]  # the full-size uniform G-II's build
    gpu_build = g["startup_per_particle"] * m * (c["build_graded_per_particle"] / uniform_per_particle if graded else 1.0)
    gwhat = g["what"] + ("; the global scheme's solve not measured on a GPU, not counted"
                         if params.numerics.scheme == "global" else "")
    src = "reference"
    if here.get("cuda"):
        gpu_build, gpu_step, gwhat = _calibrated(here["cuda"], n, m, m_step, graded, "block",
                                                 _loglog(c["build"], m) if m else 0.0)
        src = "this machine"
    else:
        gwhat += REFERENCE_NOTE
    out["cuda"] = {"build_s": gpu_build, "step_s": gpu_step, "total_s": gpu_build + steps * gpu_step, "what": gwhat,
                   "source": src}
    return out


def format_duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 3 * 86400:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.1f} days"


def pick_device(device, scene, settings, what="run"):
    """``device`` as given, else the default (cuda:0 when present); a scene estimated to take
    longer than ``CPU_CONFIRM_S`` on the CPU is refused on a machine without a GPU unless the
    CPU was asked for by name."""
    if device is not None:
        return device
    device = default_device()
    if device == "cpu":
        est = estimate_wall(scene, settings)
        if est["cpu"]["total_s"] > CPU_CONFIRM_S:
            raise ParameterError(
                f"scene {scene.name} would take about {format_duration(est['cpu']['total_s'])} on this machine's CPU "
                f"(no CUDA GPU found; estimate from {RATES_SOURCE.split(' (')[0]}, "
                f"one GPU: about {format_duration(est['cuda']['total_s'])}): pass --device cpu to {what} it on the "
                f"CPU anyway, or run it on a machine with a GPU")
    return device


class LineProgress:
    """A stream for the progress bar when it does not go to a terminal: the bar's ``\\r``
    redraws become one line every ``interval`` seconds (and the last one at the end);
    everything else passes through."""

    def __init__(self, stream, interval: float = PROGRESS_INTERVAL):
        self.stream, self.interval = stream, float(interval)
        self._pending = None
        self._last = -math.inf

    def write(self, s: str):
        if s.startswith("\r"):
            line = s[1:].rstrip()
            now = time.monotonic()
            if now - self._last >= self.interval:
                self._last = now
                self.stream.write(line + "\n")
                self._pending = None
            else:
                self._pending = line
            return
        if s == "\n":  # the bar's end: its final state
            if self._pending is not None:
                self.stream.write(self._pending + "\n")
                self._pending = None
            return
        if self._pending is not None and s.startswith("\n"):
            self.stream.write(self._pending + "\n")
            self._pending = None
        self.stream.write(s)

    def flush(self):
        self.stream.flush()

    def isatty(self):
        return False


def _progress_stream(stream, interval):
    tty = getattr(stream, "isatty", None)
    if interval is None and tty is not None and tty():
        return stream
    return LineProgress(stream, PROGRESS_INTERVAL if interval is None else interval)


def _resume_hint(out, device):
    return f"warpfilm resume {out}" + (f" --device {device}" if device else "")


def _device_kind(dev) -> str:
    return "cpu" if str(dev).startswith("cpu") else "cuda"


def _estimate(scene, settings, dev):
    """The estimate printed beside a run's measured time (``estimate_wall`` for its device),
    or None where the scene cannot be estimated."""
    try:
        return estimate_wall(scene, settings)[_device_kind(dev)]
    except Exception:  # noqa: BLE001 (an estimate never stops a run)
        return None


def estimate_line(est: dict, took: float) -> str:
    """"estimated X (its source), took Y (ratio)" for the end of a run."""
    whose = "this machine's rates" if est.get("source") == "this machine" else "another machine's rates"
    return (f"wall time: estimated {est['total_s']:.1f} s from {whose} ({est['what']}), took {took:.1f} s "
            f"({took / max(est['total_s'], 1e-9):.2f}x the estimate)")


def _report(stream, sim, stats, out, writer, t0, device=None, world: int = 0, est=None):
    total = time.perf_counter() - t0
    who = f"world {world}: " if sim.model.nworlds > 1 else ""
    if stats.get("wall_limited"):
        why = signal.Signals(stats["signal"]).name if stats.get("signal") else "wall limit"
        stream.write(f"{who}{why}: stopped at t = {stats['time'] / 3600:.3f} h (step {stats['step']}, "
                     f"{stats['cells']} cells) after {stats['wall_s']:.1f} s stepping, checkpoint written; "
                     f"continue with: {_resume_hint(out, device)}\n")
        return
    stream.write(f"{who}done: {stats['cells']} cells at t = {stats['time'] / 3600:.3f} h after {stats['steps']} steps; "
                 f"{stats['wall_s']:.1f} s stepping ({stats['cell_steps_per_s']:.3g} cell-steps/s"
                 f"{' of the batch' if who else ''}), {total:.1f} s in all; {writer.nframes} frames in {out}\n")
    line = trust_region_line(sim.model, stats)
    if line:
        stream.write(f"  {who}{line}\n")
    if est is not None:
        stream.write(f"  {who}{estimate_line(est, total)}\n")


def trust_region_line(model, stats: dict) -> str:
    """The trust region's clip rate of a run's stepping (``drive``'s counters ``capped_here``,
    ``steps``, ``cell_steps``): clipped cell-steps in all, per step and as a fraction of the
    cell-steps; '' when ``numerics.displacement_cap`` is off (nothing can be clipped)."""
    cap = float(model.displacement_cap)  # 0 with explicit stiffness: the cap is the implicit step's
    if not cap > 0:
        return ""
    n = int(stats.get("capped_here", stats.get("capped", 0)))
    steps = max(int(stats.get("steps", 0)), 1)
    cs = float(stats.get("cell_steps") or 0.0)
    frac = f", {100.0 * n / cs:.3g}% of {cs:.4g} cell-steps" if cs > 0 else ""
    total = int(stats.get("capped", n))
    since = f"; {total} since the run's start" if total != n else ""
    # an accuracy hint: these cell-steps moved less than their solve asked for
    return (f"trust region (numerics.displacement_cap = {cap:g} um): {n} cell-steps clipped in this run's "
            f"{int(stats.get('steps', 0))} steps ({n / steps:.3g} per step{frac}){since}")


def exit_status(stats: dict) -> int:
    """0 finished; 128 + N stopped by signal N; ``EXIT_WALL_LIMIT`` stopped at the wall limit."""
    if stats.get("signal"):
        return 128 + int(stats["signal"])
    return EXIT_WALL_LIMIT if stats.get("wall_limited") else 0


def check_output_path(out, what="--out"):
    """The folder of an output file must exist and be writable (one line otherwise)."""
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    if out.is_dir():
        raise ParameterError(f"{what} {out} is a folder: give a file name, e.g. {out / 'run.h5'}")
    if not parent.is_dir():
        raise ParameterError(f"{what} {out}: the folder {parent} does not exist (create it first)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ParameterError(f"{what} {out}: the folder {parent} is not writable")


def build(scenes, device=None, gel_networks=None, progress=None):
    """The model and simulation of one scene or of several (a batch of worlds,
    ``warpfilm.worlds.check_batch``), every world's seed cells placed:
    ``model, sim = build([load_scene("colony")], device="cpu")``. With a gel each world builds
    its own network (``warpfilm.worlds.build_gels``; ``gel_networks``: their stored networks,
    one per world, for a resume; ``progress``: a stream for the builder's progress)."""
    scenes = list(scenes)
    check_batch(scenes)
    s0 = scenes[0]
    worlds = [s.params for s in scenes] if len(scenes) > 1 else None
    model = Model(s0.params, s0.effects, s0.box, device=device, worlds=worlds)
    if model.has("gel"):
        build_gels(model, [s.seeds["position"] for s in scenes] if len(scenes) > 1 else s0.seeds["position"],
                   progress=progress, networks=gel_networks, fine_radius=scene_fine_radius(scenes),
                   fine_height=scene_fine_height(scenes))
    sim = Simulation(model, capacity=s0.run.get("capacity", 64))
    for w, s in enumerate(scenes):
        sim.add_cells(s.seeds["position"], s.seeds["director"], s.seeds["length"], world=w)
    return model, sim


def scene_region(scene):
    """The graded gel's spacing field of ``scene`` (``warpfilm.grading.FineRegion`` about its
    seed cells' ball, ``warpfilm.grading.seed_ball``), or None for a uniform gel."""
    r = scene_fine_radius([scene])
    if r is None:
        return None
    return FineRegion.of(scene.params, seed_ball(scene.seeds["position"])[0], r, scene_fine_height([scene]))


def scene_fine_radius(scenes) -> float | None:
    """The graded gel's fine region radius [µm] for a batch of scenes (``warpfilm.grading``:
    ``gel.fine_radius`` or sized from each scene's duration and growth; the largest), None for
    a uniform gel."""
    if scenes[0].params.gel.grading != "on":
        return None
    return max(fine_radius(s.params, s.effects, np.asarray(s.seeds["position"]).reshape(-1, 3).shape[0],
                           s.settings(), seed_radius=seed_ball(s.seeds["position"])[1]) for s in scenes)


def scene_fine_height(scenes) -> float:
    """The lens-shaped fine region's height [µm] for a batch of scenes (``warpfilm.grading.fine_height``:
    ``gel.fine_height`` or sized from each scene; the largest), 0 for the ball or a uniform gel."""
    if scenes[0].params.gel.grading != "on":
        return 0.0
    return max(fine_height(s.params, s.effects, np.asarray(s.seeds["position"]).reshape(-1, 3).shape[0],
                           s.settings(), seed_radius=seed_ball(s.seeds["position"])[1]) for s in scenes)


def build_scene(scene, device=None, gel_network: dict | None = None, progress=None):
    """The model of a scene (``warpfilm.scene.Scene``) and a Simulation with its seed cells
    placed: ``model, sim = build_scene(load_scene("colony"), device="cpu")`` (``build`` of one
    scene; ``gel_network``: the stored network of a run file, used instead of building one)."""
    return build([scene], device=device, gel_networks=None if gel_network is None else [gel_network],
                 progress=progress)


def _many(x) -> bool:
    return isinstance(x, (list, tuple))


@contextlib.contextmanager
def _locked(paths, stream):
    """Every run file's writer lock, taken in order and released in reverse (``WriterLock``)."""
    with contextlib.ExitStack() as stack:
        for p in paths:
            lock = stack.enter_context(WriterLock(p))
            if lock.note:
                stream.write(f"warpfilm: {lock.note}\n")
        yield


def start(scene, out, device=None, duration=None, overwrite=False, progress=True, stream=sys.stderr,
          wall_limit=None, progress_interval=None):
    """Build ``scene`` on ``device`` and run it into the run file ``out`` (frames + checkpoints);
    with ``wall_limit`` [s] of stepping, stop there at a checkpoint (continue with ``resume``).
    ``scene`` and ``out`` may be lists: the scenes run as the worlds of one batch
    (``warpfilm.worlds``, docs/worlds.md), world w into its own ordinary run file ``out[w]``.
    ``progress_interval`` [s]: progress as one line per interval (default: a redrawn bar on a
    terminal, a line every ``PROGRESS_INTERVAL`` s otherwise). Returns the counters of the run
    (a dict; a list of them, one per world, for lists)."""
    many = _many(scene)
    scenes, outs = (list(scene), [Path(o) for o in out]) if many else ([scene], [Path(out)])
    if len(outs) != len(scenes):
        raise ParameterError(f"a batch of {len(scenes)} worlds needs {len(scenes)} run files, got {len(outs)}")
    if len(set(map(str, outs))) != len(outs):
        raise ParameterError("the run files of a batch must be distinct")
    t0 = time.perf_counter()
    settings = [s.settings(duration) for s in scenes]
    for o in outs:
        check_output_path(o)
    dev = pick_device(device, scenes[0], settings[0])
    est = None if many else _estimate(scenes[0], settings[0], dev)
    with _locked(outs, stream):
        for o in outs:
            if not overwrite and o.exists():
                raise FileExistsError(f"{o} exists: choose another --out or pass --overwrite")
        model, sim = build(scenes, device=dev, progress=stream if progress else None)
        what = scenes[0].name if not many else f"batch of {len(scenes)} worlds ({scenes[0].name})"
        stream.write(f"warpfilm run {what}: {model.describe()}\n")
        if sim.gel is not None:
            stream.write(sim.gel.describe() + "\n")
        pstream = _progress_stream(stream, progress_interval) if progress else stream
        with contextlib.ExitStack() as files:
            writers = [files.enter_context(RunWriter(o, world_model(model, w), s, settings[w], capacity=sim.capacity,
                                                     overwrite=overwrite))
                       for w, (s, o) in enumerate(zip(scenes, outs))]
            ends = [end_step(st["duration"], model.dt) for st in settings]
            stats = _go(sim, writers, settings, ends, progress, pstream, wall_limit)
        for w, st in enumerate(stats):
            _report(stream, sim, st, outs[w], writers[w], t0, device, w, est)
    return stats if many else stats[0]


def clean_stop(fn, stream, what="a checkpoint"):
    """``fn(should_stop)`` with SIGTERM and SIGINT turned into a clean stop: ``should_stop()``
    becomes true, the run writes ``what`` at its next host check and returns (a second signal
    interrupts at once). Returns (fn's result, the signal number or None)."""
    signals = []

    def handler(signum, frame):
        if signals:
            raise KeyboardInterrupt
        signals.append(signum)
        stream.write(f"\nwarpfilm: {signal.Signals(signum).name}: stopping at the next host check with {what}\n")

    old = {}
    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGTERM, signal.SIGINT):
            old[s] = signal.signal(s, handler)
    try:
        res = fn(lambda: bool(signals))
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    return res, (signals[0] if signals else None)


def _go(sim, writers, settings, ends, progress, stream, wall_limit=None):
    """``drive`` into ``writers`` with a clean stop on SIGTERM/SIGINT (``clean_stop``); the
    signal goes into every world's counters."""
    stats, sig = clean_stop(lambda should_stop: drive(
        sim, writers, settings, ends, progress=progress, stream=stream, wall_limit=wall_limit,
        should_stop=should_stop), stream, "a checkpoint" if len(writers) == 1 else "checkpoints")
    for st in stats:
        st["signal"] = sig
    return stats


def _finished(scene, settings, ck) -> bool:
    dt = Model(scene.params, scene.effects, scene.box, device="cpu").dt
    return int(ck["ints"]["step"]) >= end_step(settings["duration"], dt) or bool(
        settings.get("stop_count") and int(ck["ints"]["count"]) >= settings["stop_count"])


def resume(path, device=None, duration=None, progress=True, stream=sys.stderr, wall_limit=None,
           progress_interval=None):
    """Continue the run in ``path`` from its newest checkpoint, to the scene's duration (or to a
    new total ``duration`` [s] from t = 0). Frames after that checkpoint are dropped and
    recomputed; on the same device the continuation is bit-identical on the CPU. ``path`` may
    be a list (the run files of a batch): their unfinished worlds continue as one batch from
    their newest checkpoints, which must be at one step; finished ones are left as they are
    (their entries in the returned list are None)."""
    many = _many(path)
    paths = [Path(p) for p in path] if many else [Path(path)]
    t0 = time.perf_counter()
    for p in paths:  # a file that is not a whole run file fails here, before the lock
        with open_run(p):
            pass
    info = []
    for p in paths:
        with open_run(p) as run:
            ck = run.checkpoint()
            if ck is None:
                raise ParameterError(f"{p}: holds no checkpoint (killed before its first frame); start it again")
            info.append({"scene": run.scene, "settings": run.settings, "ck": ck, "net": run.gel_network(),
                         "dt": float(run.attrs["time_step"])})
    if duration is not None:
        if not duration > 0:
            raise ParameterError(f"--duration = {duration}: must be > 0 s (the new total simulated time)")
        for p, i in zip(paths, info):
            t_ck = float(i["ck"]["clock"][0])
            if duration <= t_ck:
                raise ParameterError(f"--duration = {duration} s is not after the checkpoint at t = {t_ck:.6g} s: "
                                     f"give the new total simulated time from t = 0, > {t_ck:.6g} s")
            i["settings"]["duration"] = float(duration)
    todo = [k for k, i in enumerate(info) if not many or not _finished(i["scene"], i["settings"], i["ck"])]
    if not todo:
        return [None] * len(paths)
    steps = {int(info[k]["ck"]["ints"]["step"]) for k in todo}
    if len(steps) > 1:
        raise ParameterError(f"resume: the unfinished worlds' checkpoints are at different steps {sorted(steps)}: "
                             "resume their files one by one (warpfilm resume FILE)")
    with _locked([paths[k] for k in todo], stream):
        scenes = [info[k]["scene"] for k in todo]
        settings = [info[k]["settings"] for k in todo]
        dev = pick_device(device, scenes[0], settings[0], what="resume")
        nets = [info[k]["net"] for k in todo] if info[todo[0]]["net"] is not None else None
        model, sim = build(scenes, device=dev, gel_networks=nets)
        for k in todo:
            if model.dt != info[k]["dt"]:
                raise ParameterError(f"{paths[k]}: time step {info[k]['dt']} s in the file, {model.dt} s rebuilt: "
                                     "not the same model")
        sim.restore([info[k]["ck"] for k in todo])
        ends = [end_step(st["duration"], model.dt) for st in settings]
        if many:
            stream.write(f"warpfilm resume batch of {len(todo)} worlds from step {sim.state.steps} on {model.device}\n")
        else:
            ck = info[0]["ck"]
            stream.write(f"warpfilm resume {scenes[0].name}: from t = {sim.state.time / 3600:.3f} h (step "
                         f"{sim.state.steps}, {sim.count} cells, frame {ck['frame']}) to t = "
                         f"{settings[0]['duration'] / 3600:.3f} h on {model.device}\n")
        pstream = _progress_stream(stream, progress_interval) if progress else stream
        with contextlib.ExitStack() as files:
            writers = []
            for w, k in enumerate(todo):
                f = prepare_resume(paths[k], info[k]["ck"]["frame"])
                f.attrs["run_settings"] = json.dumps(settings[w])
                writers.append(files.enter_context(RunWriter(paths[k], world_model(model, w),
                                                             settings=settings[w], _file=f)))
            stats = _go(sim, writers, settings, ends, progress, pstream, wall_limit)
        for w, k in enumerate(todo):
            _report(stream, sim, stats[w], paths[k], writers[w], t0, device, w)
    if not many:
        return stats[0]
    out = [None] * len(paths)
    for w, k in enumerate(todo):
        out[k] = stats[w]
    return out
