"""Studies on Dask (warpfilm/study.py, docs/studies.md): study files and their errors, the
t intervals, a 2-worker LocalCluster end to end, no work on a second run, an invalid value
as an error row, a worker killed mid-study, the report's figures. CPU, ~1 min on 2 cores."""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import tomllib

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from warpfilm.params import ParameterError
from warpfilm.study import (
    diff_ci,
    load_study,
    mean_ci,
    read_status,
    read_table,
    report,
    run_study,
    scene_toml,
    t_quantile,
)

# very short colony runs: 4 cells (~2 h), Δt = 1.8 s, a frame (and checkpoint) every 20 min
FAST = ["run.stop_count=4", "numerics.steps_per_doubling=2000.0", "run.frame_interval=1200.0"]


def study_file(tmp_path, name, values, seeds=(1, 2), extra=(), times='"every_frame"', axis="cell.shell_modulus"):
    p = tmp_path / f"{name}.toml"
    sets = ", ".join(json.dumps(s) for s in [*FAST, *extra])
    p.write_text(f'name = "{name}"\nscene = "colony"\nset = [{sets}]\nseeds = {list(seeds)}\n\n'
                 f'[[axis]]\nfield = "{axis}"\nvalues = {json.dumps(values)}\n\n'
                 f'[observe]\nquantities = ["count", "radius", "S", "on_glass_fraction", "pressure"]\n'
                 f'times = {times}\n')
    return p


def test_t_quantile_and_intervals():
    # Student's t 97.5% quantiles from tables: df 1, 7, 30; the normal limit 1.959964
    for df, q in ((1, 12.7062047), (7, 2.3646243), (30, 2.0422725), (1e7, 1.9599640)):
        assert t_quantile(0.975, df) == pytest.approx(q, rel=1e-6)
    m, h, n = mean_ci([1.0, 2.0, 3.0, 4.0])
    assert (m, n) == (2.5, 4) and h == pytest.approx(3.1824463 * np.std([1, 2, 3, 4], ddof=1) / 2, rel=1e-6)
    assert np.isnan(mean_ci([5.0])[1]) and mean_ci([np.nan, 2.0])[2] == 1
    d, h = diff_ci([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert d == 0.0 and h > 0  # same ensembles: CI holds zero
    d, h = diff_ci([10.0, 10.5, 11.0, 10.2], [1.0, 1.5, 0.8, 1.2])
    assert d - h > 0  # far apart: CI excludes zero


def test_study_file_errors(tmp_path):
    ok = study_file(tmp_path, "ok", [300.0, 600.0])
    st = load_study(ok)
    assert len(st.points) == 4 and len({p.id for p in st.points}) == 4
    want = {(a, s) for a in (300.0, 600.0) for s in (1, 2)}
    assert {(p.values["cell.shell_modulus"], p.seed) for p in st.points} == want
    assert all(p.data["dynamics"]["seed"] == p.seed for p in st.points)
    again = tomllib.loads(scene_toml(st.points[0].data))  # the scene as run, written as a scene file
    assert again == st.points[0].data

    def bad(text, *words):
        p = tmp_path / "bad.toml"
        p.write_text(text)
        with pytest.raises(ParameterError) as e:
            load_study(p)
        for w in words:
            assert w in str(e.value), str(e.value)

    head = 'scene = "colony"\n'
    bad(head + '[[axis]]\nfield = "gel.modulous"\nvalues = [1.0]\n', "gel.modulous", "lattice_constant")
    bad(head + '[[axis]]\nfield = "cell.shell_modulus"\nlog = {start = 0.0, stop = 5.0, num = 3}\n', "log.start", "> 0")
    bad(head + '[[axis]]\nfield = "cell.shell_modulus"\nvalues = [1.0]\nlinear = {start = 1, stop = 2, num = 2}\n',
        "exactly one")
    bad(head + 'combine = "cross"\n', "combine", "product", "zip")
    bad(head + 'replicas = 0\n', "replicas", ">= 1")
    bad(head + '[observe]\nquantities = ["radius", "curvature"]\n', "curvature", "contact_angle")
    bad('scene = "g2-small"\n[observe]\nquantities = ["pressure"]\n', "pressure", "'stress' effect")
    bad(head + 'set = ["substrate.adhesion=-1"]\n', "substrate.adhesion")
    bad('scene = "nowhere"\n', "scene", "built-in")
    bad(head + 'colour = 1\n', "colour", "study field")
    zip2 = (head + 'combine = "zip"\n[[axis]]\nfield = "cell.shell_modulus"\nvalues = [1.0, 2.0]\n'
            '[[axis]]\nfield = "substrate.adhesion"\nvalues = [1.0]\n')
    bad(zip2, "equal length")


@pytest.fixture(scope="module")
def client():
    from distributed import Client

    from warpfilm.study import local_cluster

    cluster, _ = local_cluster(workers=2, device="cpu", dashboard_address=":0")
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_local_cluster_study_rerun_and_report(tmp_path, client):
    src = study_file(tmp_path, "tiny", [300.0, 600.0])
    ws = tmp_path / "ws"
    log = open(tmp_path / "log.txt", "w")
    res = run_study(src, ws, client=client, device="cpu", stream=log, progress_interval=5)
    assert (res.submitted, res.done, res.failed, res.left) == (4, 4, 0, 0)
    tab, meta = read_table(ws)
    assert meta["axes"] == ["cell.shell_modulus"]
    done = tab["status"] == "done"
    assert done.all()
    pts = {(r, float(e), int(s)) for r, e, s in zip(tab["run_id"], tab["cell.shell_modulus"], tab["seed"])}
    assert len(pts) == 4 and {(e, s) for _, e, s in pts} == {(a, s) for a in (300.0, 600.0) for s in (1, 2)}
    for rid in {p[0] for p in pts}:  # each point: its run file, its scene as run, observables at every frame
        pdir = ws / "points" / rid
        assert (pdir / "run.h5").is_file() and (pdir / "scene.toml").is_file()
        rows = json.loads((pdir / "observables.json").read_text())
        assert len(rows) >= 5 and rows[0]["time_h"] == 0.0 and rows[0]["count"] == 1 and rows[-1]["count"] >= 4
        sel = tab["run_id"] == rid
        assert int(sel.sum()) == len(rows)
        assert np.allclose(np.array(tab["radius_um"][sel], float), [r["radius_um"] for r in rows])
        assert np.all(np.array(tab["on_glass_fraction"][sel], float) > 0.5)  # a young colony lies on the glass
    assert (ws / "results.csv").read_text().count("\n") == len(tab["run_id"]) + 1

    # a second run does no work: nothing submitted, no point touched
    stamps = {p: p.stat().st_mtime_ns for p in ws.glob("points/*/*")}
    res2 = run_study(ws, stream=log)  # the workspace alone; no cluster is started for nothing
    assert (res2.submitted, res2.done) == (0, 4)
    assert stamps == {p: p.stat().st_mtime_ns for p in ws.glob("points/*/*")}

    files = report(ws)
    names = {f.name for f in files}
    assert {"count.png", "radius_um.png", "S.png", "mean_pressure_Pa.png", "summary.csv"} <= names
    assert all(f.stat().st_size > 1000 for f in files if f.suffix == ".png")
    summ = (ws / "report" / "summary.csv").read_text().splitlines()
    assert summ[0].split(",")[:3] == ["cell.shell_modulus", "time_h", "observable"]
    # the summary's mean of the first time is the replica mean of the table
    first = summ[1].split(",")
    e, t, col = float(first[0]), float(first[1]), first[2]
    sel = (np.array(tab["cell.shell_modulus"], float) == e) & (np.round(np.array(tab["time_h"], float), 6) == t)
    assert float(first[3]) == pytest.approx(np.mean(np.array(tab[col][sel], float)))


def test_invalid_value_is_an_error_row(tmp_path, client):
    src = study_file(tmp_path, "bad", [300.0, -5.0], seeds=(1,), times='"last"')
    res = run_study(src, tmp_path / "ws", client=client, device="cpu", stream=open(os.devnull, "w"))
    assert (res.done, res.failed, res.left) == (1, 1, 0)
    tab, _ = read_table(tmp_path / "ws")
    e = np.array(tab["cell.shell_modulus"], float)
    bad = e == -5.0
    assert list(tab["status"][bad]) == ["failed"] and list(tab["status"][~bad]) == ["done"]
    assert "cell.shell_modulus" in tab["error"][bad][0] and "allowed" in tab["error"][bad][0]
    assert np.isnan(float(tab["radius_um"][bad][0])) and float(tab["count"][~bad][0]) >= 4


def test_killed_worker_loses_no_point(tmp_path):
    """Two `dask worker` processes on a scheduler; one is SIGKILLed while it runs a point
    (after another point finished): the finished point is kept as it was, the killed one
    resumes from its checkpoint on the surviving worker and every point completes."""
    from distributed import LocalCluster

    longer = ["run.stop_count=8", "numerics.steps_per_doubling=4000.0", "run.frame_interval=600.0"]
    src = study_file(tmp_path, "kill", [300.0, 600.0], extra=longer, times='"last"')
    ws = tmp_path / "ws"
    cluster = LocalCluster(n_workers=0, processes=True, dashboard_address=":0")
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", cluster.scheduler_address,
                               "--nthreads", "1", "--no-nanny", "--name", f"w{i}"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for i in range(2)]
    try:
        out = {}
        th = threading.Thread(target=lambda: out.update(r=run_study(
            src, ws, scheduler=cluster.scheduler_address, device="cpu", stream=open(os.devnull, "w"),
            progress_interval=2)))
        th.start()
        from warpfilm.io import open_run

        pids = {p.pid: p for p in procs}
        victim = before = None
        t0 = time.time()
        while victim is None and th.is_alive() and time.time() - t0 < 120:
            time.sleep(0.05)
            st = {d.name: read_status(d) for d in (ws / "points").glob("*")} if (ws / "points").exists() else {}
            done = {k: s for k, s in st.items() if s.get("state") == "done"}
            for k, s in st.items():
                run_file = ws / "points" / k / "run.h5"
                # a point started after another finished is far from its own end (the points
                # take alike long): killing one about to finish would race its done write
                fresh = done and s.get("started", 0) > max(d.get("finished", 0) for d in done.values())
                if fresh and s.get("state") == "running" and s.get("pid") in pids and run_file.exists():
                    try:
                        with open_run(run_file) as r:
                            nf = len(r.frames)
                    except Exception:  # noqa: BLE001 (being created)
                        continue
                    if nf >= 2:
                        before = {kk: dict(ss) for kk, ss in done.items()}
                        os.kill(s["pid"], signal.SIGKILL)
                        pids[s["pid"]].wait()  # reaped, as its parent (nanny, shell, batch system) would
                        victim = k
                        assert read_status(ws / "points" / k)["state"] == "running", "killed after it finished"
                        break
        assert victim is not None, "no point was running with frames after another had finished"
        th.join(150)
        assert not th.is_alive()
        res = out["r"]
        assert (res.done, res.failed, res.left) == (4, 0, 0)
        s = read_status(ws / "points" / victim)
        assert s["attempt"] == 2 and s["resumed"] is True and s["pid"] != before.get(victim, {}).get("pid", -1)
        for k, old in before.items():  # finished points were not run again
            assert read_status(ws / "points" / k) == old
        with open_run(ws / "points" / victim / "run.h5") as r:
            assert r.frames[-1].count >= 8
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
        cluster.close()


def test_foreign_lock_of_a_dead_attempt(tmp_path):
    """A rescheduled point whose previous attempt ran on another host: its writer lock is
    removed only when it is that attempt's and its heartbeat is stale."""
    import io

    from warpfilm import study

    run = tmp_path / "run.h5"
    lock = tmp_path / "run.h5.lock"
    stale = {"state": "running", "host": "node7", "pid": 42, "heartbeat": time.time() - study.STALE_S - 1}
    for other, old, kept in (({"host": "node7", "pid": 42}, stale, False),
                             ({"host": "node7", "pid": 43}, stale, True),  # another writer's lock
                             ({"host": "node7", "pid": 42}, {**stale, "state": "done"}, True)):
        lock.write_text(json.dumps(other))
        study._break_foreign_lock(run, old, io.StringIO())
        assert lock.exists() == kept


def test_cli_lists_builtin_studies_and_names_bad_input(tmp_path, capsys):
    from warpfilm.cli import main
    from warpfilm.study import builtin_studies

    names = set(builtin_studies())
    for full in ("gel-modulus", "shell-modulus", "adhesion", "substrate-friction"):
        assert {full, full + "-small"} <= names
    assert main(["studies"]) == 0
    out = capsys.readouterr().out
    assert all(n in out for n in names)
    for n in names:  # every built-in study is valid, and its small variant is a small scene
        st = load_study(n)
        assert len(st.seeds) >= 3 and len(st.points) >= 2 * len(st.seeds)  # at least two settings
        if n.endswith("-small"):
            assert st.points[0].data["name"] in ("colony", "g1-small", "g2-small")
    assert main(["study", "gel-modulus-small"]) == 2  # no --out
    assert "--out" in capsys.readouterr().err
    assert main(["study", str(tmp_path), "--status"]) == 2
    assert "not a study workspace" in capsys.readouterr().err


def test_gpu_cluster_pins_one_device_per_worker(monkeypatch):
    """With GPUs the local cluster has one worker per card, each seeing only its own card
    (CUDA_VISIBLE_DEVICES) and holding GPU=1; checked here with two pretended GPUs."""
    from distributed import Client

    from warpfilm.study import run as study_run

    monkeypatch.setattr(study_run, "gpu_count", lambda: 2)
    cluster, kind = study_run.local_cluster(dashboard_address=":0")
    try:
        assert kind == "cuda"
        with Client(cluster) as c:
            seen = c.run(lambda: os.environ.get("CUDA_VISIBLE_DEVICES"))
            assert sorted(seen.values()) == ["0", "1"]
            res = [w["resources"] for w in c.scheduler_info()["workers"].values()]
            assert res == [{"GPU": 1}, {"GPU": 1}]
            # a task asking for the whole GPU: two of them never run on one worker at once
            f = [c.submit(lambda i: (os.environ["CUDA_VISIBLE_DEVICES"], time.time(), time.sleep(0.3) or time.time()),
                          i, resources={"GPU": 1.0}, pure=False) for i in range(4)]
            spans = {}
            for dev, t0, t1 in c.gather(f):
                spans.setdefault(dev, []).append((t0, t1))
            for s in spans.values():
                s.sort()
                assert all(b[0] >= a[1] for a, b in zip(s, s[1:]))
    finally:
        cluster.close()


def test_small_points_packed_into_worlds_give_the_same_results(tmp_path, client):
    """--worlds 4: the four points of a study run as one batch of worlds (warpfilm.worlds); each
    point's observables and frames are bit for bit those of the points run one by one."""
    import h5py

    from warpfilm.study.run import pack_points

    src = study_file(tmp_path, "packed", [300.0, 600.0])
    st = load_study(src)
    assert [len(t) for t in pack_points(st.points, 4, on_gpu=False)] == [4]
    assert [len(t) for t in pack_points(st.points, "auto", on_gpu=False)] == [1, 1, 1, 1]  # CPU: none by default
    assert [len(t) for t in pack_points(st.points, 3, on_gpu=True)] == [3, 1]
    log = open(tmp_path / "log.txt", "w")
    one, four = tmp_path / "one", tmp_path / "four"
    assert run_study(src, one, client=client, device="cpu", stream=log, worlds=1).done == 4
    assert run_study(src, four, client=client, device="cpu", stream=log, worlds=4).done == 4
    assert "packed into 1 batches" in (tmp_path / "log.txt").read_text()
    for p in st.points:
        a, b = one / "points" / p.id, four / "points" / p.id
        assert json.loads((a / "observables.json").read_text()) == json.loads((b / "observables.json").read_text())
        assert len(read_status(b)["batch"]) == 4 and "batch" not in read_status(a)
        with h5py.File(a / "run.h5", "r") as fa, h5py.File(b / "run.h5", "r") as fb:
            for name in ("cells/position", "cells/director", "cells/stress", "frames/time", "frames/count"):
                assert np.array_equal(fa[name][()], fb[name][()]), name
