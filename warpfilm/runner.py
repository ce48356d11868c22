"""Starting and resuming runs: a scene, a device, a run file (what ``warpfilm run/resume`` do)."""
from __future__ import annotations

import json
import math
import signal
import sys
import threading
import time

from .params import ParameterError


def default_device():
    import warp as wp

    return "cuda:0" if wp.is_cuda_available() else "cpu"


def _report(stream, sim, stats, out, writer, t0):
    total = time.perf_counter() - t0
    if stats.get("wall_limited"):
        why = signal.Signals(stats["signal"]).name if stats.get("signal") else "wall limit"
        stream.write(f"{why}: stopped at t = {sim.state.time / 3600:.3f} h (step {sim.state.steps}, "
                     f"{stats['cells']} cells) after {stats['wall_s']:.1f} s stepping, checkpoint written; "
                     f"continue with: warpfilm resume {out}\n")
        return
    stream.write(f"done: {stats['cells']} cells at t = {sim.state.time / 3600:.3f} h after {stats['steps']} steps; "
                 f"{stats['wall_s']:.1f} s stepping ({stats['cell_steps_per_s']:.3g} cell-steps/s), {total:.1f} s in all; "
                 f"{writer.nframes} frames in {out}\n")


def start(scene, out, device=None, duration=None, overwrite=False, progress=True, stream=sys.stderr,
          wall_limit=None) -> dict:
    """Build ``scene`` on ``device`` and run it into the run file ``out`` (frames + checkpoints);
    with ``wall_limit`` [s] of stepping, stop there at a checkpoint (continue with ``resume``)."""
    from .io import RunWriter

    t0 = time.perf_counter()
    device = device or default_device()
    settings = scene.settings(duration)
    if not overwrite:
        from pathlib import Path

        if Path(out).exists():
            raise FileExistsError(f"{out} exists: choose another --out or pass --overwrite")
    model, sim = scene.build(device=device, progress=stream if progress else None)
    stream.write(f"warpfilm run {scene.name}: {model.describe()}\n")
    if sim.gel is not None:
        stream.write(sim.gel.describe() + "\n")
    with RunWriter(out, sim, scene, settings, overwrite=overwrite) as writer:
        stats = _go(sim, writer, settings, None, progress, stream, wall_limit)
    _report(stream, sim, stats, out, writer, t0)
    return stats


def _go(sim, writer, settings, end_step, progress, stream, wall_limit=None):
    """Run with SIGTERM and SIGINT turned into a clean stop: at the next host check a
    checkpoint is written and the run returns (a second signal interrupts at once)."""
    signals = []

    def handler(signum, frame):
        if signals:
            raise KeyboardInterrupt
        signals.append(signum)
        stream.write(f"\nwarpfilm: {signal.Signals(signum).name}: stopping at the next host check with a checkpoint\n")

    old = {}
    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGTERM, signal.SIGINT):
            old[s] = signal.signal(s, handler)
    try:
        stats = sim.run(settings["duration"], writer=writer, frame_interval=settings.get("frame_interval") or None,
                        progress=progress, stop_count=settings.get("stop_count") or None, stream=stream,
                        end_step=end_step, wall_limit=wall_limit, should_stop=lambda: bool(signals))
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    stats["signal"] = signals[0] if signals else None
    return stats


def resume(path, device=None, duration=None, progress=True, stream=sys.stderr, wall_limit=None) -> dict:
    """Continue the run in ``path`` from its newest checkpoint, to the scene's duration (or to a
    new total ``duration`` [s] from t = 0). Frames after that checkpoint are dropped and
    recomputed; on the same device the continuation is bit-identical on the CPU."""
    from .io import RunWriter, open_run, prepare_resume, restore

    t0 = time.perf_counter()
    with open_run(path) as run:
        ck = run.checkpoint()
        if ck is None:
            raise ParameterError(f"{path}: holds no checkpoint (killed before its first frame); start it again")
        scene = run.scene
        settings = run.settings
        network = run.gel_network()
        dt_file = float(run.attrs["time_step"])
    if duration is not None:
        settings["duration"] = float(duration)
    device = device or default_device()
    model, sim = scene.build(device=device, gel_network=network)
    if model.dt != dt_file:
        raise ParameterError(f"{path}: time step {dt_file} s in the file, {model.dt} s rebuilt: not the same model")
    restore(sim, ck)
    end_step = int(math.ceil(settings["duration"] / model.dt - 1e-9))
    stream.write(f"warpfilm resume {scene.name}: from t = {sim.state.time / 3600:.3f} h (step {sim.state.steps}, "
                 f"{sim.count} cells, frame {ck['frame']}) to t = {settings['duration'] / 3600:.3f} h on {model.device}\n")
    f = prepare_resume(path, ck["frame"])
    f.attrs["run_settings"] = json.dumps(settings)
    with RunWriter(path, sim, settings=settings, _file=f) as writer:
        stats = _go(sim, writer, settings, end_step, progress, stream, wall_limit)
    _report(stream, sim, stats, path, writer, t0)
    return stats
