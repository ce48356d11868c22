"""One point on a worker: run or resume it in its directory, heartbeat, observables."""
from __future__ import annotations

import copy
import json
import os
import socket
import threading
import time
import traceback
from pathlib import Path

import numpy as np

from .spec import HEARTBEAT_S, MIN_CELLS_BIPOLAR, OBSERVABLES, STALE_S, scene_toml
from .status import _write_json, read_status
from .workspace import write_resolved


def _frames_at(frames, times, settings):
    """(requested time [s], frame or None) for each time the study asks for."""
    if not frames:
        return []
    if times == "last":
        return [(settings.get("duration", frames[-1].time), frames[-1])]
    if times == "every_frame":
        return [(f.time, f) for f in frames]
    tol = max(0.5 * (settings.get("frame_interval") or 0.0), 1.0)
    ft = np.array([f.time for f in frames])
    out = []
    for t in times:
        k = int(np.argmin(np.abs(ft - t)))
        out.append((t, frames[k] if abs(ft[k] - t) <= tol else None))
    return out


def observe_run(run, quantities, times) -> list:
    """Rows {time_h, frame_time_h, <columns>} of a run file's frames at the study's times."""
    from ..analysis import BipolarOrder, Nematic, Shape, StressInvariants
    from ..interface import LocalInterface
    from ..observables import GelDisplacement, OnGlass

    scene = run.scene
    on_sub = "substrate" in scene.effects
    frames = run.frames
    gd = None
    if "gel_displacement" in quantities and frames and frames[0].gel is not None:
        gd = GelDisplacement(frames[0].gel["position"], scene.seeds["position"][0],
                             scene.params.gel.void_radius + 2.0)
    rows = []
    for t, fr in _frames_at(frames, times, run.settings):
        th = round(t / 3600.0, 6) if times == "every_frame" else t / 3600.0  # 4.0, not 3.999999894 (float32 clock)
        row = {"time_h": th, "frame_time_h": fr.time / 3600.0 if fr is not None else float("nan")}
        row.update({OBSERVABLES[q][0]: float("nan") for q in quantities})
        if fr is not None:
            c = fr.cells
            n = len(c["length"])
            want = set(quantities)
            if "count" in want:
                row["count"] = n
            if n:
                if want & {"radius", "height", "aspect_ratio", "contact_angle", "vertical_fraction"}:
                    sh = Shape(on_substrate=on_sub).compute(fr)
                    vals = {"radius": sh.radius, "height": sh.height, "aspect_ratio": sh.aspect_ratio,
                            "contact_angle": sh.contact_angle, "vertical_fraction": sh.vertical_fraction}
                    for q in want & set(vals):
                        row[OBSERVABLES[q][0]] = float(vals[q])
                if "S" in want:
                    row["S"] = float(Nematic(on_substrate=on_sub).compute(fr).order)
                if "on_glass_fraction" in want:
                    row["on_glass_fraction"] = OnGlass().compute(fr).fraction
                if want & {"S_b", "boundary_layer"} and n >= MIN_CELLS_BIPOLAR:
                    b = BipolarOrder(LocalInterface(on_substrate=on_sub)).compute(fr)  # docs/analysis.md: the local interface
                    row["S_b"], row["boundary_layer_um"] = float(b.order), float(b.boundary_layer)
                if want & {"pressure", "tau_eq", "alignment"} and "stress" in c:
                    si = StressInvariants().compute(fr)
                    for q, v in (("pressure", si.pressure), ("tau_eq", si.tau_eq), ("alignment", si.alignment)):
                        row[OBSERVABLES[q][0]] = float(np.mean(v))
            if gd is not None and fr.gel is not None:
                row["gel_displacement_um"] = gd.compute(fr).mean
        keep = {"time_h", "frame_time_h", *(OBSERVABLES[q][0] for q in quantities)}
        rows.append({k: v for k, v in row.items() if k in keep})
    return rows


class _Heartbeat:
    def __init__(self, pdir: Path, status: dict):
        self.pdir, self.status = pdir, status
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self):
        while not self.stop.wait(HEARTBEAT_S):
            self.status["heartbeat"] = time.time()
            _write_json(self.pdir / "status.json", self.status)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join()


def run_point(pdir, data: dict, quantities, times, device=None) -> dict:
    """Run (or resume) one point in its directory and write its observables; returns the
    small result {id, state, error, wall_s, rows}. Runs on a Dask worker; never raises for
    a failing point (its error is recorded in status.json)."""
    from ..io import open_run
    from ..runner import default_device, resume, start
    from ..scene import scene_from_dict

    pdir = Path(pdir)
    pdir.mkdir(parents=True, exist_ok=True)
    old = read_status(pdir)
    if old.get("state") == "done":  # a task rescheduled after its worker died may find it done
        return {"id": pdir.name, "state": "done", "wall_s": old.get("wall_s"),
                "rows": json.loads((pdir / "observables.json").read_text())}
    dev = device if device not in (None, "auto", "cuda") else ("cuda:0" if device == "cuda" else default_device())
    status = {"state": "running", "id": pdir.name, "host": socket.gethostname(), "pid": os.getpid(),
              "device": dev, "started": time.time(), "heartbeat": time.time(),
              "attempt": int(old.get("attempt", 0)) + 1, "resumed": False, "software": _software()}
    worker = _worker_name()
    if worker is not None:
        status["worker"] = str(worker)
    _write_json(pdir / "status.json", status)
    out = pdir / "run.h5"
    t0 = time.perf_counter()
    try:
        (pdir / "scene.toml").write_text(scene_toml(data))
        write_resolved(pdir, data)
        with open(pdir / "log.txt", "a") as log, _Heartbeat(pdir, status):
            log.write(f"--- attempt {status['attempt']} on {status['host']} pid {status['pid']} device {dev} "
                      f"{time.strftime('%Y-%m-%d %H:%M:%S')}\n")
            log.flush()
            scene = scene_from_dict(copy.deepcopy(data), scene_toml(data))
            has_ck = False
            if out.exists():
                try:
                    with open_run(out) as r:
                        has_ck = r.checkpoint() is not None
                except (ValueError, OSError, KeyError):
                    has_ck = False
            _break_foreign_lock(out, old, log)
            if has_ck:
                status["resumed"] = True
                stats = resume(out, device=dev, progress=False, stream=log)
            else:
                stats = start(scene, out, device=dev, overwrite=True, progress=False, stream=log)
        if _stopped(stats):  # a signal: the run stopped at a checkpoint, unfinished; resumed by the next call
            return _interrupted(pdir, status, stats, t0)
        wall = time.perf_counter() - t0
        return _done(pdir, status, stats, wall, wall, stats["wall_s"], quantities, times)
    except Exception as e:  # a failing point records its error; the study goes on
        msg = f"{type(e).__name__}: {e}".strip()
        with open(pdir / "log.txt", "a") as log:
            log.write(traceback.format_exc())
        status.update(state="failed", error=msg, finished=time.time(), wall_s=time.perf_counter() - t0)
        status.pop("heartbeat", None)
        _write_json(pdir / "status.json", status)
        return {"id": pdir.name, "state": "failed", "error": msg, "wall_s": status["wall_s"], "rows": []}


def run_points(pdirs, datas, quantities, times, device=None) -> list:
    """Run several small points as the worlds of one batch (``warpfilm.runner.start`` of a list),
    each into its own directory and run file exactly as ``run_point`` would (on the CPU the
    files are bit for bit the same). A point already done is skipped; if any point has a run
    file from an earlier attempt, or the batch fails, every point not done runs alone
    (``run_point``: a resume, or its own error in its own status). Returns one result per point."""
    from ..runner import default_device, start
    from ..scene import scene_from_dict

    pdirs = [Path(d) for d in pdirs]
    results = [None] * len(pdirs)
    todo = []
    for k, pdir in enumerate(pdirs):
        pdir.mkdir(parents=True, exist_ok=True)
        old = read_status(pdir)
        if old.get("state") == "done":
            results[k] = {"id": pdir.name, "state": "done", "wall_s": old.get("wall_s"),
                          "rows": json.loads((pdir / "observables.json").read_text())}
        else:
            todo.append(k)
    alone = any((pdirs[k] / "run.h5").exists() for k in todo) or len(todo) < 2
    if not alone:
        dev = device if device not in (None, "auto", "cuda") else ("cuda:0" if device == "cuda" else default_device())
        t0 = time.perf_counter()
        statuses = []
        try:
            scenes = []
            for k in todo:
                pdir, data = pdirs[k], datas[k]
                old = read_status(pdir)
                status = {"state": "running", "id": pdir.name, "host": socket.gethostname(), "pid": os.getpid(),
                          "device": dev, "started": time.time(), "heartbeat": time.time(),
                          "attempt": int(old.get("attempt", 0)) + 1, "resumed": False, "software": _software(),
                          "batch": [pdirs[j].name for j in todo]}
                _write_json(pdir / "status.json", status)
                statuses.append(status)
                (pdir / "scene.toml").write_text(scene_toml(data))
                write_resolved(pdir, data)
                scenes.append(scene_from_dict(copy.deepcopy(data), scene_toml(data)))
            log_path = pdirs[todo[0]] / "log.txt"
            with open(log_path, "a") as log, _Heartbeats([pdirs[k] for k in todo], statuses):
                log.write(f"--- batch of {len(todo)} worlds ({', '.join(pdirs[k].name for k in todo)}) on "
                          f"{socket.gethostname()} pid {os.getpid()} device {dev} {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
                log.flush()
                for k in todo[1:]:
                    with open(pdirs[k] / "log.txt", "a") as lk:
                        lk.write(f"--- run as a world of the batch logged in {log_path}\n")
                stats = start(scenes, [pdirs[k] / "run.h5" for k in todo], device=dev, overwrite=True,
                                  progress=False, stream=log)
            wall = time.perf_counter() - t0
            for (k, status, st) in zip(todo, statuses, stats):
                results[k] = (_interrupted(pdirs[k], status, st, t0) if _stopped(st) else
                              _done(pdirs[k], status, st, wall, wall / len(todo), st["batch_wall_s"], quantities,
                                    times))
            return results
        except Exception:  # noqa: BLE001 (the points run alone below, each recording its own outcome)
            with open(pdirs[todo[0]] / "log.txt", "a") as log:
                log.write(traceback.format_exc())
                log.write("--- the batch failed: its points run one by one\n")
            for k in todo:
                results[k] = None
                (pdirs[k] / "run.h5").unlink(missing_ok=True)
                if read_status(pdirs[k]).get("state") != "done":
                    _write_json(pdirs[k] / "status.json", {"state": "left", "id": pdirs[k].name})
    for k in todo:
        if results[k] is None:
            results[k] = run_point(pdirs[k], datas[k], quantities, times, device)
    return results


def _stopped(stats) -> bool:
    """The run came back unfinished: stopped by a signal (or a wall limit) at a checkpoint
    (``warpfilm.driver.drive``: ``wall_limited``; a world that had ended before keeps False)."""
    return bool(stats.get("wall_limited"))


def _interrupted(pdir: Path, status: dict, stats: dict, t0: float) -> dict:
    """Record a point stopped before its end (its run file holds a checkpoint): ``interrupted``,
    resumed by the next ``warpfilm study`` of the workspace; no observables are written."""
    why = f"signal {stats['signal']}" if stats.get("signal") else "wall limit"
    status.update(state="interrupted", stopped=why, finished=time.time(), wall_s=time.perf_counter() - t0,
                  stepping_s=stats.get("wall_s"), steps=stats.get("steps"))
    status.pop("heartbeat", None)
    _write_json(pdir / "status.json", status)
    return {"id": pdir.name, "state": "interrupted", "error": f"stopped by {why} at a checkpoint",
            "wall_s": status["wall_s"], "rows": []}


def _done(pdir: Path, status: dict, st: dict, wall: float, share: float, stepping: float, quantities,
          times) -> dict:
    """Record a finished point: its observables and status (``wall`` its status's wall time,
    ``share`` the result's: a batch's wall over its worlds; ``stepping`` [s])."""
    from ..io import open_run

    with open_run(pdir / "run.h5") as r:
        rows = observe_run(r, quantities, times)
    _write_json(pdir / "observables.json", rows)
    status.update(state="done", finished=time.time(), wall_s=wall, stepping_s=stepping,
                  steps=st["steps"], cells=st["cells"])
    status.pop("heartbeat", None)
    _write_json(pdir / "status.json", status)
    return {"id": pdir.name, "state": "done", "wall_s": share, "rows": rows}


class _Heartbeats:
    """``_Heartbeat`` for each point of a batch."""

    def __init__(self, pdirs, statuses):
        self.beats = [_Heartbeat(d, s) for d, s in zip(pdirs, statuses)]

    def __enter__(self):
        for b in self.beats:
            b.__enter__()
        return self

    def __exit__(self, *exc):
        for b in self.beats:
            b.__exit__(*exc)


def _break_foreign_lock(out: Path, old: dict, log):
    """The writer lock of this point's previous attempt on another host: Dask rescheduled the
    point because that worker died, but the lock (``warpfilm.lock.WriterLock``) can only check
    writers on its own host. Once the previous attempt's heartbeat is older than STALE_S, its
    writer is gone: remove the lock (a lock of any other writer is left alone)."""
    from ..lock import lock_path

    lock = lock_path(out)
    try:
        other = json.loads(lock.read_text())
    except (OSError, ValueError):
        return
    if other.get("host") == socket.gethostname() or old.get("state") != "running":
        return  # the same host: WriterLock itself tells a dead writer from a live one
    if (other.get("host"), other.get("pid")) != (old.get("host"), old.get("pid")):
        return
    wait = STALE_S - (time.time() - float(old.get("heartbeat", 0.0)))
    if wait > 0:
        log.write(f"waiting {wait:.0f} s for the heartbeat of the previous attempt (pid {other.get('pid')} on "
                  f"{other.get('host')}) to go stale before taking over its run file\n")
        log.flush()
        time.sleep(wait)
    log.write(f"removed the writer lock of the previous attempt (pid {other.get('pid')} on {other.get('host')}, "
              f"no heartbeat for {STALE_S:.0f} s)\n")
    lock.unlink(missing_ok=True)


def _software() -> str:
    """warpfilm's version and, in a git checkout, its commit (+dirty): points are named by
    their resolved scene, not by the code, so the status says which code ran them."""
    import subprocess

    from .. import __version__

    try:
        here = Path(__file__).resolve().parent
        rev = subprocess.run(["git", "-C", str(here), "describe", "--always", "--dirty"], capture_output=True,
                             text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        rev = ""
    return f"warpfilm {__version__}" + (f" ({rev})" if rev else "")


def _worker_name():
    try:
        from distributed import get_worker

        return get_worker().name
    except (ImportError, ValueError):
        return None
