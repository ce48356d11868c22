"""``warpfilm reproduce``: the claims' studies into one resumable workspace, in priority order,
within a wall-clock budget.

The workspace::

    WS/reproduce.json              what asked for it (created, last call)
    WS/points/<id>/                every point of every study (the study runner's point folder:
                                   scene.toml, run.h5, status.json, observables.json, log.txt);
                                   a point is named by its scene, so two studies that hold the
                                   same scene share one run
    WS/studies/<study>/            a study workspace (study.toml, study.json, results.parquet/csv)
                                   whose ``points`` is a link to ../../points: ``warpfilm study
                                   WS/studies/<study> --status`` and ``study-report`` read it

A finished point is never run again; an interrupted one resumes from its checkpoint (the study
runner's ``run_point``). The wall limit stops the call cleanly: a point that the estimate says
cannot finish in the time left is not started (``start_late`` starts it anyway), and at the
limit the running point is stopped at a checkpoint (SIGTERM to this process, which the run
turns into a clean stop) and recorded interrupted.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..params import ParameterError
from .claims import CLAIMS, ordered_studies

EXIT_WALL_LIMIT = 75  # as warpfilm run --wall-limit: stopped with work left ("try again")


def study_name(src) -> str:
    """A study's name: a built-in's own, a study file's ``name``."""
    from ..study import builtin_studies, load_study

    return str(src) if str(src) in builtin_studies() else load_study(src).name


def study_dir(ws: Path, src) -> Path:
    return Path(ws) / "studies" / study_name(src)


def init_workspace(ws, studies) -> Path:
    """``WS`` with its shared ``points`` folder and one study workspace per name in ``studies``
    (its ``points`` a link to the shared folder). Returns WS."""
    from ..study import prepare_workspace

    ws = Path(ws)
    (ws / "points").mkdir(parents=True, exist_ok=True)
    for src in studies:
        d = study_dir(ws, src)
        d.mkdir(parents=True, exist_ok=True)
        link = d / "points"
        if not link.exists() and not link.is_symlink():
            link.symlink_to(Path("..") / ".." / "points", target_is_directory=True)
        prepare_workspace(src, d)
    # several processes may share WS (each re-checks a point before running it): the record is
    # replaced whole (never seen half written), and its study list also holds every study folder
    # there, so one process's update cannot drop another's
    from ..study.status import _write_json

    meta = ws / "reproduce.json"
    info = json.loads(meta.read_text()) if meta.is_file() else {"created": time.strftime("%Y-%m-%d %H:%M:%S")}
    here = {p.name for p in (ws / "studies").iterdir() if (p / "study.toml").is_file()}
    info["studies"] = sorted(set(info.get("studies", [])) | here | {study_name(s) for s in studies})
    _write_json(meta, info)
    return ws


@dataclass
class PlanRow:
    study: str
    claims: list
    point: object  # warpfilm.study.Point
    state: str
    estimate_s: float  # on the device asked for
    label: str = ""


@dataclass
class Plan:
    size: str
    device: str
    rows: list = field(default_factory=list)

    @property
    def todo(self) -> list:
        return [r for r in self.rows if r.state not in ("done", "failed")]


def _device_kind(device) -> str:
    return "cpu" if device in (None, "cpu") else "cuda"


def _label(p) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in p.values.items()) + f", seed {p.seed}"


def estimate_point(data: dict, kind: str, cache: dict | None = None) -> float:
    """The scene's wall-time estimate [s] on ``kind`` (cpu or cuda): ``warpfilm run --check``'s
    (``runner.estimate_wall``), NaN where the scene does not build. Cached per scene less its seed."""
    from ..runner import estimate_wall
    from ..scene import scene_from_dict

    key = json.dumps({k: v for k, v in data.items() if k != "dynamics"}, sort_keys=True, default=str) + \
        json.dumps({k: v for k, v in data.get("dynamics", {}).items() if k != "seed"}, sort_keys=True)
    if cache is not None and key in cache:
        return cache[key][kind]
    try:
        import copy

        est = estimate_wall(scene_from_dict(copy.deepcopy(data)))
        val = {"cpu": est["cpu"]["total_s"], "cuda": est["cuda"]["total_s"]}
    except Exception:  # noqa: BLE001 (an invalid point: it runs and records its error)
        val = {"cpu": math.nan, "cuda": math.nan}
    if cache is not None:
        cache[key] = val
    return val[kind]


def make_plan(ws, claims, size: str, device=None, studies=None) -> Plan:
    """Every point of the claims' studies at ``size`` in run order, with its state in the
    workspace ``ws`` (None: every point left) and its estimate on ``device``."""
    from ..study import effective_state, load_study, read_status

    kind = _device_kind(device)
    order = ordered_studies(claims, size) if studies is None else studies
    plan, cache, seen = Plan(size, device or "the default device"), {}, set()
    for name, cl in order:
        st = load_study(name)
        for p in st.points:
            if ws is not None:
                state = effective_state(read_status(Path(ws) / "points" / p.id))
            else:
                state = "left"
            if p.id in seen:  # the same scene in an earlier study: run there
                state = "shared"
            seen.add(p.id)
            plan.rows.append(PlanRow(name, cl, p, state, estimate_point(p.data, kind, cache), _label(p)))
    return plan


def _fmt_s(s: float) -> str:
    from ..runner import format_duration

    return "?" if not math.isfinite(s) else format_duration(s)


def format_plan(plan: Plan, wall_limit=None) -> str:
    """The plan as text: per study its claims and points (state, estimate), the totals, and
    which of the points left fit in ``wall_limit`` [s]."""
    kind = _device_kind(plan.device if plan.device != "the default device" else None)
    what = "one H100, runner.estimate_wall (warpfilm run --check)" if kind == "cuda" else \
        "this machine's CPU, runner.estimate_wall (warpfilm run --check)"
    lines = [f"warpfilm reproduce --plan: size {plan.size}, device {plan.device}; estimates per run on {what}, "
             "frames and first-use compilation not included"]
    budget = float(wall_limit) if wall_limit else math.inf
    used, fits, k = 0.0, 0, 0
    cur = None
    for r in plan.rows:
        if r.study != cur:
            cur = r.study
            rows = [x for x in plan.rows if x.study == cur]
            left = [x for x in rows if x.state not in ("done", "failed", "shared")]
            tot = sum(x.estimate_s for x in left if math.isfinite(x.estimate_s))
            lines.append(f"{cur} (claims {', '.join(map(str, r.claims))}): {len(rows)} runs, "
                         f"{sum(x.state == 'done' for x in rows)} done, {len(left)} to run, ≈ {_fmt_s(tot)}")
        mark = ""
        if r.state not in ("done", "failed", "shared"):
            k += 1
            est = r.estimate_s if math.isfinite(r.estimate_s) else 0.0
            if used + est <= budget:
                used += est
                fits += 1
                mark = f"  #{k}"
            else:
                mark = f"  #{k} (beyond the wall limit)"
        lines.append(f"  {r.point.id}  {r.state:11s} {r.label:48s} ≈ {_fmt_s(r.estimate_s)}{mark}")
    todo = [r for r in plan.rows if r.state not in ("done", "failed", "shared")]
    total = sum(r.estimate_s for r in todo if math.isfinite(r.estimate_s))
    lines.append(f"total: {len(plan.rows)} runs, {sum(r.state == 'done' for r in plan.rows)} done, {len(todo)} to run, "
                 f"≈ {_fmt_s(total)}" + (f"; {fits} of them fit in the wall limit of {_fmt_s(budget)} (≈ {_fmt_s(used)})"
                                         if wall_limit else ""))
    return "\n".join(lines)


class _Deadline:
    """The wall limit and SIGTERM/SIGINT as a clean stop. Between points a signal sets a flag
    (``stopped``: no further point is started). While a point runs, the stop is handed to the run
    as one SIGTERM once the run's own handler (``runner.clean_stop``, installed after the model is
    built) is in place — a signal that came during the build would otherwise be lost — and the
    run stops at its next host check with a checkpoint. At the wall limit the same happens."""

    def __init__(self, wall_limit, stream):
        self.t0 = time.monotonic()
        self.limit = None if wall_limit is None else float(wall_limit)
        self.stream, self.signum, self.timer, self.old = stream, None, None, {}
        self.running = False  # a point is running (set around run_point)
        self._handed = False  # the stop has been handed to the running point
        self._lock = threading.Lock()

    def left(self) -> float:
        return math.inf if self.limit is None else self.limit - (time.monotonic() - self.t0)

    @property
    def stopped(self) -> bool:
        return self.signum is not None or self.left() <= 0

    def _handler(self, signum, frame):
        self.signum = signum
        self.stream.write(f"warpfilm reproduce: {signal.Signals(signum).name}: no further point is started\n")
        if self.running:
            threading.Thread(target=self._hand_over, daemon=True).start()

    def _fire(self):
        self.stream.write(f"warpfilm reproduce: the wall limit of {self.limit:g} s is reached: the running point "
                          "stops at a checkpoint\n")
        self.stream.flush()
        self._hand_over()

    def _hand_over(self):
        """One SIGTERM to this process once a running point's own handler is installed."""
        while True:
            with self._lock:
                if not self.running or self._handed:
                    return
                if signal.getsignal(signal.SIGTERM) != self._handler:  # a bound method: == not is
                    self._handed = True
                    os.kill(os.getpid(), signal.SIGTERM)
                    return
            time.sleep(0.2)

    def point(self, running: bool):
        with self._lock:
            self.running = running
            if running:
                self._handed = False

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGTERM, signal.SIGINT):
                self.old[s] = signal.signal(s, self._handler)
        if self.limit is not None:
            self.timer = threading.Timer(max(self.limit, 0.0), self._fire)
            self.timer.daemon = True
            self.timer.start()
        return self

    def __exit__(self, *exc):
        if self.timer is not None:
            self.timer.cancel()
        for s, h in self.old.items():
            signal.signal(s, h)


@dataclass
class RunResult:
    done: int = 0  # points finished in this call
    failed: int = 0
    interrupted: int = 0
    skipped_done: int = 0  # points already done before this call
    left: int = 0  # points of the plan not done at the end
    stopped: str = ""  # why the call ended early ("" if it ran its plan)
    walls: dict = field(default_factory=dict)  # study → wall times [s] of its points finished here


def run_plan(ws, claims, size, device=None, wall_limit=None, start_late=False, shard=None, stream=sys.stderr,
             studies=None, write_tables=True) -> RunResult:
    """Run the points of the claims' studies at ``size`` that are not done into the workspace
    ``ws`` (``init_workspace``), in priority order, on ``device``, for at most ``wall_limit`` [s]
    of wall time. ``shard``: (i, n): every n-th point of the plan, from the i-th, first, then the
    other shards' points not yet taken (one process per GPU or CPU lane). ``studies``: [(study, claims)] instead of the claims' (tests)."""
    from ..study import effective_state, load_study, read_status, run_point

    order = ordered_studies(claims, size) if studies is None else studies
    ws = init_workspace(ws, [s for s, _ in order])
    kind = _device_kind(device)
    res = RunResult()
    cache, seen, todo = {}, set(), []
    for name, cl in order:
        st = load_study(name)
        for p in st.points:
            if p.id in seen:
                continue
            seen.add(p.id)
            p_index = len(seen) - 1  # the point's place in the whole plan: the shards' stable key
            state = effective_state(read_status(ws / "points" / p.id))
            if state == "done":
                res.skipped_done += 1
            elif state == "failed":
                res.failed += 1
            elif state == "running":
                stream.write(f"  point {p.id} ({name}: {_label(p)}) looks running (fresh heartbeat): left to "
                             "whoever runs it\n")
            else:
                todo.append((p_index, name, st, p))
    if shard is not None:
        # this lane's share first (every n-th point of the whole plan, from the i-th: the same share
        # whenever the lane starts, whatever the others have done), then the others' in order —
        # each point's state is re-read just before it runs, so a point another lane took is
        # skipped and a lane that stopped early leaves nothing undone
        i, n = shard
        todo = [t for t in todo if t[0] % n == i] + [t for t in todo if t[0] % n != i]
    todo = [t[1:] for t in todo]
    stream.write(f"warpfilm reproduce: size {size}, claims {', '.join(map(str, claims))}; {res.skipped_done} points "
                 f"done before, {len(todo)} to run{f' (shard {shard[0]}/{shard[1]})' if shard else ''} on "
                 f"{device or 'the default device'} in {ws}"
                 + (f", wall limit {wall_limit:g} s" if wall_limit is not None else "") + "\n")
    dev = None if device in (None, "auto") else device
    with _Deadline(wall_limit, stream) as dl:
        for k, (name, st, p) in enumerate(todo):
            if dl.stopped:
                res.stopped = res.stopped or ("signal" if dl.signum else "wall limit")
                break
            walls = res.walls.get(name)
            est = (sum(walls) / len(walls)) if walls else estimate_point(p.data, kind, cache)
            if not start_late and math.isfinite(est) and est > dl.left():
                res.stopped = (f"wall limit: the next point ({name}: {_label(p)}) needs ≈ {_fmt_s(est)}, "
                               f"{_fmt_s(max(dl.left(), 0.0))} left")
                break
            now = effective_state(read_status(ws / "points" / p.id))
            if now in ("done", "running"):  # another process over the same workspace took it since the plan
                stream.write(f"  [{k + 1}/{len(todo)}] {name}: {p.id} ({_label(p)}): {now} elsewhere, skipped\n")
                res.skipped_done += now == "done"
                continue
            stream.write(f"  [{k + 1}/{len(todo)}] {name}: {p.id} ({_label(p)}), ≈ {_fmt_s(est)}\n")
            stream.flush()
            dl.point(True)
            if dl.left() <= 0 or dl.signum is not None:  # the limit came between the check and here
                threading.Thread(target=dl._hand_over, daemon=True).start()
            try:
                r = run_point(ws / "points" / p.id, p.data, st.quantities, st.times, dev)
            finally:
                dl.point(False)
            if r["state"] == "done":
                res.done += 1
                res.walls.setdefault(name, []).append(float(r.get("wall_s") or 0.0))
                stream.write(f"      done in {_fmt_s(float(r.get('wall_s') or 0.0))}\n")
            elif r["state"] == "interrupted":
                res.interrupted += 1
                res.stopped = res.stopped or ("wall limit" if dl.left() <= 0 else "signal")
                stream.write(f"      {r.get('error')}: the next call resumes it\n")
                break
            else:
                res.failed += 1
                stream.write(f"      failed: {r.get('error')}\n")
    if write_tables:
        _write_tables(ws, order, stream)
    states = [effective_state(read_status(ws / "points" / p.id)) for p in _all_points(order)]
    res.left = sum(s not in ("done", "failed") for s in states)
    stream.write(f"warpfilm reproduce: {res.done} done here, {res.failed} failed, {res.interrupted} interrupted, "
                 f"{res.left} left of {len(states)}" + (f"; stopped: {res.stopped}" if res.stopped else "")
                 + (f"; the next call resumes: warpfilm reproduce --out {ws} ..." if res.left else "") + "\n")
    return res


def _all_points(order):
    from ..study import load_study

    seen = {}
    for name, _ in order:
        for p in load_study(name).points:
            seen.setdefault(p.id, p)
    return list(seen.values())


def _write_tables(ws, order, stream):
    from ..study import load_study, write_table

    for name, _ in order:
        try:
            write_table(study_dir(ws, name), load_study(name))
        except ImportError:
            stream.write("  note: pyarrow is not installed: no tables written (the points' observables.json "
                         "hold every result; `warpfilm reproduce --report` reads them)\n")
            return


def run_sharded(args_list, ngpu, stream=sys.stderr) -> int:
    """One ``warpfilm reproduce`` process per GPU (``CUDA_VISIBLE_DEVICES=i``, ``--device cuda:0
    --shard i/N``) over the same workspace; their largest exit status."""
    procs = []
    for i in range(ngpu):
        env = dict(os.environ, CUDA_VISIBLE_DEVICES=str(i))
        cmd = [sys.executable, "-m", "warpfilm", "reproduce", *args_list, "--device", "cuda:0", "--shard", f"{i}/{ngpu}"]
        stream.write(f"  GPU {i}: {' '.join(cmd)}\n")
        procs.append(subprocess.Popen(cmd, env=env))

    def forward(signum, frame):
        for pr in procs:
            if pr.poll() is None:
                pr.send_signal(signum)

    old = {s: signal.signal(s, forward) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        codes = [pr.wait() for pr in procs]
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    return max(codes)


def claims_title(claims) -> str:
    return "; ".join(f"{c} {CLAIMS[c].title}" for c in claims)


def check_wall_limit(v):
    if v is not None and not (v > 0 and math.isfinite(v)):
        raise ParameterError(f"--wall-limit {v!r} is not allowed: expected seconds > 0")
    return v
