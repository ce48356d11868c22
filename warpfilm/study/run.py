"""Running a study on Dask: the local cluster, submission, study-level progress."""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..params import ParameterError
from .point import run_point, run_points
from .spec import Point
from .status import _write_json, effective_state, read_status
from .table import write_table
from .workspace import migrate, open_workspace, prepare_workspace, status_table


def gpu_count() -> int:
    try:
        import warp as wp

        wp.init()
        return wp.get_cuda_device_count()
    except Exception:  # noqa: BLE001 (no CUDA driver)
        return 0


def local_cluster(workers: int | None = None, device: str | None = None, runs_per_gpu: int = 1,
                  dashboard_address: str = ":8787"):
    """One worker per GPU, each pinned to its device (CUDA_VISIBLE_DEVICES) and holding the
    resource GPU=1; or ``workers`` single-thread CPU workers (default: one per core)."""
    import logging

    from distributed import LocalCluster, Nanny, Scheduler, SpecCluster

    ngpu = 0 if device == "cpu" else gpu_count()
    if ngpu:
        n = min(ngpu, workers or ngpu)
        specs = {f"gpu{i}": {"cls": Nanny, "options": {"nthreads": runs_per_gpu, "resources": {"GPU": 1},
                                                         "env": {"CUDA_VISIBLE_DEVICES": str(i)}, "memory_limit": 0,
                                                         "silence_logs": logging.WARNING}}
                 for i in range(n)}
        return SpecCluster(workers=specs, scheduler={"cls": Scheduler, "options": {
            "dashboard_address": dashboard_address}}, silence_logs=logging.WARNING), "cuda"
    n = workers or os.cpu_count() or 1
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=dashboard_address,
                        memory_limit=0, silence_logs=logging.WARNING), "cpu"


@dataclass
class StudyResult:
    workspace: Path
    submitted: int
    done: int
    failed: int
    left: int
    table: Path | None


#: a point is *small* — it may share a batch of worlds (warpfilm.worlds) with others — when its
#: scene's estimated agents (cells at the end + gel particles, ``runner.estimate_wall``) are at
#: most this many (docs/worlds.md: below it a point cannot fill a GPU)
WORLDS_SMALL_AGENTS = 50_000
#: at most this many agents in all in one batch, and at most ``WORLDS_MAX`` worlds
WORLDS_MAX_AGENTS = 400_000
WORLDS_MAX = 64


def _pack_key(data: dict) -> str:
    """What the points of one batch must share: the scene less the per-world fields."""
    import json

    from ..model import WORLD_FIELDS

    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for f in WORLD_FIELDS:
        sec, name = f.split(".")
        if isinstance(d.get(sec), dict):
            d[sec].pop(name, None)
    if isinstance(d.get("run"), dict):
        for name in ("duration", "stop_count"):
            d["run"].pop(name, None)
    return json.dumps(d, sort_keys=True, default=str)


def pack_points(points, worlds, on_gpu: bool) -> list:
    """The points as tasks: lists of points run as the worlds of one batch (one-point lists run
    alone). ``worlds``: "auto" (batches of small points on a GPU, none on the CPU, where a
    batch saves only launch overhead and takes the points off the other workers), 1 (never), or
    N ≥ 2 (batches of up to N small points on any device). Points are batched only with points
    whose scenes differ in ``WORLD_FIELDS``, ``run.duration`` and ``run.stop_count`` alone."""
    from ..runner import estimate_wall
    from ..scene import scene_from_dict

    if worlds == "auto":
        limit = WORLDS_MAX if on_gpu else 1
    else:
        limit = int(worlds)
        if limit < 1:
            raise ParameterError(f"--worlds = {worlds!r} is not allowed: expected auto or an integer >= 1")
    if limit == 1:
        return [[p] for p in points]
    groups, tasks = {}, []
    for p in points:
        try:
            est = estimate_wall(scene_from_dict(p.data))
            agents = est["cells_end"] + est["particles"]
        except Exception:  # noqa: BLE001 (an invalid point runs alone and records its error)
            tasks.append([p])
            continue
        if agents > WORLDS_SMALL_AGENTS:
            tasks.append([p])
            continue
        g = groups.setdefault(_pack_key(p.data), [[], 0.0])
        if len(g[0]) >= limit or g[1] + agents > WORLDS_MAX_AGENTS:
            tasks.append(g[0])
            g[0], g[1] = [], 0.0
        g[0].append(p)
        g[1] += agents
    tasks += [g[0] for g in groups.values() if g[0]]
    return tasks


def select_points(points, only) -> list:
    """The points whose axis values match every ``only`` selector: ``"FIELD=V1,V2,..."`` (a
    study axis; numbers compare to a relative 1e-9, other values as their text)."""
    if not only:
        return list(points)
    sel = []
    for spec in only:
        name, eq, vals = str(spec).partition("=")
        name = name.strip()
        fields = sorted({f for p in points for f in p.values})
        if not eq or not vals.strip():
            raise ParameterError(f"--only {spec!r}: expected FIELD=VALUE[,VALUE...], FIELD one of {fields}")
        if name not in fields:
            raise ParameterError(f"--only {spec!r}: {name!r} is not an axis of this study (axes: {fields})")
        sel.append((name, [v.strip().strip('"') for v in vals.split(",")]))

    def match(v, texts):
        for t in texts:
            try:
                if abs(float(v) - float(t)) <= 1e-9 * max(abs(float(v)), abs(float(t)), 1e-300):
                    return True
            except (TypeError, ValueError):
                if str(v) == t:
                    return True
        return False

    out = [p for p in points if all(match(p.values[n], texts) for n, texts in sel)]
    if not out:
        raise ParameterError(f"--only {' '.join(only)}: no point of the study matches")
    return out


def run_study(study_src, out=None, *, workers=None, scheduler=None, client=None, device=None, runs_per_gpu=1,
              retry_failed=False, stream=sys.stderr, progress_interval=30.0, dashboard_address=":8787",
              worlds="auto", in_process=False, only=None) -> StudyResult:
    """Run every point of a study that is not done (see the module docstring) and write the
    table. ``study_src``: a study file / built-in name (with ``out``) or a workspace.
    ``client``: an existing ``distributed.Client``; ``scheduler``: an address; else a
    ``LocalCluster``. ``device``: cpu, cuda (each worker's own GPU) or None (auto). ``worlds``:
    how small points are packed into batches of worlds (``pack_points``). ``in_process``: run
    the points one task after another in this process, without Dask (one GPU, or where Dask is
    not installed). ``only``: selectors ``"FIELD=V1,V2"`` (``select_points``): run just those
    points now; the others stay left for a later call."""
    if out is None:
        if not Path(study_src).is_dir():
            raise ParameterError(f"warpfilm study {study_src}: give --out DIR, the workspace for its points")
        ws, st = open_workspace(study_src)
    else:
        ws, st = prepare_workspace(study_src, out)
    migrate(ws, st, stream)  # an older workspace's points renamed to their ids; stale ones marked and named
    states = status_table(ws, st)
    todo = [r["point"] for r in states if r["state"] in ("left", "interrupted", "running")
            or (retry_failed and r["state"] == "failed")]
    if only:
        chosen = {p.id for p in select_points(st.points, only)}
        todo = [p for p in todo if p.id in chosen]
    running_elsewhere = [r["point"].id for r in states if r["state"] == "running"]
    ndone = sum(r["state"] == "done" for r in states)
    stream.write(f"warpfilm study {st.name}: {len(st.points)} points, {ndone} done, "
                 f"{sum(r['state'] == 'failed' for r in states)} failed, {len(todo)} to run in {ws}\n")
    _note_other_software(states, stream)
    if running_elsewhere:
        stream.write(f"  note: {len(running_elsewhere)} points look running (fresh heartbeat); if another "
                     f"warpfilm study works on this workspace, stop one of them\n")
    if todo and in_process:
        _run_here(ws, st, todo, device, worlds, stream)
    elif todo:
        _submit(ws, st, todo, workers, scheduler, client, device, runs_per_gpu, stream, progress_interval,
                dashboard_address, worlds)
    try:
        table = write_table(ws, st)
    except ImportError:  # pyarrow absent (a bare GPU machine): the points' files hold every result
        table = None
        stream.write("  note: pyarrow is not installed: no table written; `warpfilm study DIR` writes it where "
                     "pyarrow is (the points' observables.json files hold the results)\n")
    final = status_table(ws, st)
    res = StudyResult(ws, len(todo), sum(r["state"] == "done" for r in final),
                      sum(r["state"] == "failed" for r in final),
                      sum(r["state"] not in ("done", "failed") for r in final), table)
    where = f"table {table} (and .csv); figures: warpfilm study-report {ws}" if table else "no table (no pyarrow)"
    stream.write(f"study {st.name}: {res.done} done, {res.failed} failed, {res.left} left; {where}\n")
    return res


def _note_other_software(states, stream) -> None:
    """Say which code ran the done points when it is not this code: a point is named by its resolved
    scene, not by the code, so a change of the simulator that changes no default keeps them (on purpose: a study resumes across
    sessions) — and the user should know which rows a rerun would change."""
    from .point import _software

    here = _software()
    other = {}
    for r in states:
        sw = r["status"].get("software")
        if r["state"] == "done" and sw and sw != here:
            other[sw] = other.get(sw, 0) + 1
    if other:
        ran = ", ".join(f"{n} by {sw}" for sw, n in sorted(other.items()))
        stream.write(f"  note: done points run by other code are kept ({ran}; this is {here}): a point is "
                     f"named by its resolved scene (every parameter, defaults included), not by the code; to "
                     f"rerun one, remove its folder under points/\n")


def _submit(ws, st, todo, workers, scheduler, client, device, runs_per_gpu, stream, progress_interval,
            dashboard_address, worlds="auto"):
    from distributed import Client, wait

    own = []
    if client is None:
        if scheduler:
            client = Client(scheduler)
            dev_kind = device or "auto"
        else:
            cluster, dev_kind = local_cluster(workers, device, runs_per_gpu, dashboard_address)
            own.append(cluster)
            client = Client(cluster)
            if device is None:
                device = dev_kind
        own.insert(0, client)
    try:
        info = client.scheduler_info()
        wk = info.get("workers", {})
        gpu_workers = [w for w in wk.values() if w.get("resources", {}).get("GPU")]
        use_gpu_resource = device != "cpu" and bool(gpu_workers)
        if device not in (None, "cpu", "auto") and not gpu_workers and wk:
            stream.write("  note: no worker declares the GPU resource (start workers with --resources GPU=1); "
                         "runs are not kept from sharing a GPU\n")
        slots = len(gpu_workers) * runs_per_gpu if use_gpu_resource else sum(w.get("nthreads", 1) for w in wk.values())
        dash = client.dashboard_link
        import importlib.util

        dash_note = "" if importlib.util.find_spec("bokeh") else " (pip install bokeh to serve it)"
        stream.write(f"  scheduler {client.scheduler.address}, {len(wk)} workers, {slots} runs at a time; "
                     f"dashboard {dash}{dash_note}\n")
        resources = {"GPU": 1.0 / runs_per_gpu} if use_gpu_resource else None
        on_gpu = device not in ("cpu",) and (bool(gpu_workers) or device in ("cuda",))
        tasks = pack_points(todo, worlds, on_gpu)
        nb = sum(len(t) > 1 for t in tasks)
        if nb:
            stream.write(f"  {sum(len(t) for t in tasks if len(t) > 1)} small points packed into {nb} batches of "
                         f"worlds (--worlds {worlds}); {sum(len(t) == 1 for t in tasks)} points run alone\n")
        futs = {}
        dev = device if device not in ("auto",) else None
        for t in tasks:
            if len(t) == 1:
                p = t[0]
                f = client.submit(run_point, str(ws / "points" / p.id), p.data, st.quantities, st.times, dev,
                                  key=f"warpfilm-{st.name}-{p.id}", resources=resources, pure=False, retries=0)
            else:
                f = client.submit(run_points, [str(ws / "points" / p.id) for p in t], [p.data for p in t],
                                  st.quantities, st.times, dev, key=f"warpfilm-{st.name}-batch-{t[0].id}",
                                  resources=resources, pure=False, retries=0)
            futs[f] = t
        _progress(ws, st, futs, slots, stream, progress_interval, wait)
    finally:
        for o in own:
            o.close()


def _run_here(ws, st, todo, device, worlds, stream):
    """The points in this process, one task (a point, or a batch of worlds) after another."""
    dev = device if device not in (None, "auto") else None
    on_gpu = dev != "cpu" and (dev is not None or gpu_count() > 0)
    tasks = pack_points(todo, worlds, on_gpu)
    t0 = time.time()
    total, ndone, nfail, walls = sum(len(t) for t in tasks), 0, 0, []
    stream.write(f"  in this process (no Dask): {total} points as {len(tasks)} tasks on {dev or 'the default device'}\n")
    for t in tasks:
        pdirs = [str(ws / "points" / p.id) for p in t]
        if len(t) == 1:
            rs = [run_point(pdirs[0], t[0].data, st.quantities, st.times, dev)]
        else:
            rs = run_points(pdirs, [p.data for p in t], st.quantities, st.times, dev)
        stopped = False
        for p, r in zip(t, rs):
            if r["state"] == "done":
                ndone += 1
                walls.append(r.get("wall_s") or 0.0)
            elif r["state"] == "interrupted":
                stopped = True
                stream.write(f"  point {p.id} ({_label(p)}) {r.get('error')}: run the study again to resume it\n")
            else:
                nfail += 1
                stream.write(f"  point {p.id} ({_label(p)}) failed: {r.get('error')}\n")
        if stopped:  # a signal: the points after it are left for the next call
            stream.write("  stopped by a signal; the points not done stay left\n")
            break
        left = total - ndone - nfail
        eta = f", ETA {_hms(np.mean(walls) * left)}" if walls and left else ""
        stream.write(f"  [{_hms(time.time() - t0)}] done {ndone}/{total}, failed {nfail}, left {left}{eta}"
                     f" (last: {', '.join(_label(p) for p in t)}, {_hms(sum(r.get('wall_s') or 0 for r in rs))})\n")
        stream.flush()


def _progress(ws, st, futs, slots, stream, interval, wait):
    t0 = time.time()
    pending = set(futs)
    walls = []
    nfail = 0
    total = sum(len(t) for t in futs.values())
    while pending:
        try:
            res = wait(list(pending), timeout=interval, return_when="FIRST_COMPLETED")
            finished, pending = set(res.done), set(res.not_done)
        except TimeoutError:
            finished = set()
        for f in finished:
            task = futs[f]
            try:
                rs = f.result()
                rs = rs if isinstance(rs, list) else [rs]
            except Exception as e:  # noqa: BLE001 (worker lost too often, cancelled...)
                rs = []
                for p in task:
                    r = {"state": "failed", "error": f"{type(e).__name__}: {e}"}
                    pdir = ws / "points" / p.id
                    s = read_status(pdir)
                    s.update(state="failed", error=r["error"], finished=time.time())
                    pdir.mkdir(parents=True, exist_ok=True)
                    _write_json(pdir / "status.json", s)
                    rs.append(r)
            for p, r in zip(task, rs):
                if r["state"] == "done":
                    walls.append(r.get("wall_s") or 0.0)
                elif r["state"] == "interrupted":
                    stream.write(f"  point {p.id} ({_label(p)}) {r.get('error')}: run the study again to resume it\n")
                else:
                    nfail += 1
                    stream.write(f"  point {p.id} ({_label(p)}) failed: {r.get('error')}\n")
        ndone = len(walls)
        running = sum(effective_state(read_status(ws / "points" / p.id)) == "running" for f in pending for p in futs[f])
        left = total - ndone - nfail - running
        eta = ""
        if walls and left + running:
            eta = f", ETA {_hms(np.mean(walls) * (left + 0.5 * running) / max(slots, 1))}"
        stream.write(f"  [{_hms(time.time() - t0)}] done {ndone}/{total}, running {running}, failed {nfail}, "
                     f"left {left}{eta}\n")
        stream.flush()


def _label(p: Point) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in p.values.items()) + f", seed {p.seed}"


def _hms(s: float) -> str:
    s = round(float(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"
