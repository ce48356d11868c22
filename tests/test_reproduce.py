"""warpfilm reproduce (issue 38): the plan's order, resume without redoing a finished point, the
wall limit, pack/unpack, the report's missing points, the CLI. Real runs are a 40 min colony on
glass (about a second each on the CPU); the claims' own studies only as synthetic workspaces."""
import json
import re
import tarfile
import time
from pathlib import Path

import numpy as np
import pytest

from warpfilm.cli import main
from warpfilm.reproduce.claims import CLAIMS, PRIORITY, ordered_studies, parse_claims
from warpfilm.reproduce.pack import cut_run, pack, unpack
from warpfilm.reproduce.report import write_report
from warpfilm.reproduce.run import format_plan, init_workspace, make_plan, run_plan

TINY = """name = "tiny"
description = "a colony on glass, 40 min (tests)"
scene = "colony"
set = ["run.duration=2400.0", "run.frame_interval=600.0"]
seeds = [1, 2]

[[axis]]
field = "substrate.friction"
values = [2000.0, 20000.0]

[observe]
quantities = ["count", "radius", "height", "vertical_fraction"]
times = "every_frame"
"""


@pytest.fixture
def tiny(tmp_path):
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    return str(f)


def test_the_plan_lists_the_claims_studies_in_priority_order():
    order = [s for s, _ in ordered_studies(parse_claims("all"), "paper")]
    assert order[0] == "repro-claim2-paper"  # claim 2 first (issue 38)
    assert order.index("repro-claim346-paper") < order.index("repro-claim5-gamma-paper") \
        < order.index("repro-claim8-paper") < order.index("repro-claim10-paper") < order.index("repro-claim7-paper")
    assert len(order) == len(set(order))  # a study serving several claims runs once
    # a subset keeps the priority order whatever order it is given in
    assert [s for s, _ in ordered_studies(parse_claims("7,2"), "paper")] == ["repro-claim2-paper", "repro-claim7-paper"]
    assert dict(ordered_studies([3, 4, 6], "paper"))["repro-claim346-paper"] == [3, 4, 6]
    assert [s for s, _ in ordered_studies([2], "medium")] == ["dome-lens-medium", "dome-lens-sigma-medium"]
    assert sorted(c for g in PRIORITY for c in g) == sorted(CLAIMS)
    with pytest.raises(Exception, match="--claims '2,11'"):
        parse_claims("2,11")
    with pytest.raises(Exception, match="--size 'huge'"):
        ordered_studies([2], "huge")


def test_the_paper_size_claim_2_study_is_the_issues_grid():
    from warpfilm.study import load_study

    st = load_study("repro-claim2-paper")
    assert sorted({p.values["gel.modulus"] for p in st.points}) == [10.0, 31.6, 100.0, 316.2, 1000.0, 10000.0]
    assert st.seeds == [1, 17, 33] and len(st.points) == 18
    assert {p.data["run"]["duration"] for p in st.points} == {43200.0}  # 12 h, the scene's own
    for c in CLAIMS.values():  # every study named by a claim loads, at each size
        for s in c.paper + c.medium:
            assert len(load_study(s).seeds) >= 3, s


def test_plan_cli_prints_the_runs_in_order_with_estimates(tmp_path, capsys):
    assert main(["reproduce", "--plan", "--claims", "8,2", "--device", "cuda:0", "--wall-limit", "900",
                 "--out", str(tmp_path / "ws")]) == 0
    out = capsys.readouterr().out
    assert out.index("repro-claim2-paper (claims 2): 18 runs, 0 done, 18 to run") < out.index("repro-claim8-paper")
    # each run with its estimate (a paper-size G-II 12 h on one H100: about two minutes)
    first = next(ln for ln in out.splitlines() if ln.rstrip().endswith("#1"))
    m = re.search(r"≈ (\d+) s|≈ (\d+(?:\.\d+)?) min", first)
    assert m and 60 <= (float(m.group(1)) if m.group(1) else 60 * float(m.group(2))) <= 240, first
    assert "(beyond the wall limit)" in out
    assert "fit in the wall limit of 15 min" in out
    assert not (tmp_path / "ws").exists()  # the plan writes nothing


def test_resume_skips_done_points_and_the_wall_limit_stops_cleanly(tmp_path, tiny, capsys):
    ws = tmp_path / "ws"
    studies = [(tiny, [2])]
    # a wall limit too short for any estimate: nothing starts, all left, resumable
    r0 = run_plan(ws, [2], "medium", device="cpu", wall_limit=1e-3, studies=studies)
    assert r0.done == 0 and r0.left == 4 and r0.stopped.startswith("wall limit")
    r1 = run_plan(ws, [2], "medium", device="cpu", studies=studies)
    assert (r1.done, r1.skipped_done, r1.left, r1.failed) == (4, 0, 0, 0)
    mtimes = {p: p.stat().st_mtime_ns for p in ws.glob("points/*/run.h5")}
    assert len(mtimes) == 4
    r2 = run_plan(ws, [2], "medium", device="cpu", studies=studies)
    assert (r2.done, r2.skipped_done, r2.left) == (0, 4, 0)  # never redo a finished run
    assert {p: p.stat().st_mtime_ns for p in ws.glob("points/*/run.h5")} == mtimes
    # the study folder is a study workspace over the shared points
    sd = ws / "studies" / "tiny"
    assert (sd / "points").is_symlink() and (sd / "results.parquet").is_file()
    from warpfilm.study import format_status, open_workspace

    assert "done 4" in format_status(*open_workspace(sd))
    plan = make_plan(ws, [2], "medium", "cpu", studies=studies)
    assert [r.state for r in plan.rows] == ["done"] * 4
    assert "4 runs, 4 done, 0 to run" in format_plan(plan)


def test_a_point_another_process_finished_since_the_plan_is_not_run_again(tmp_path, tiny, monkeypatch):
    """Two processes over one workspace (CPU lanes, --shard): each re-reads a point's state just
    before running it, so a point the other finished after this one planned is skipped."""
    import warpfilm.study as study
    from warpfilm.study import load_study

    ws = tmp_path / "ws"
    real = study.run_point
    pts = load_study(tiny).points
    ran_here = []

    def lane(d, data, quantities, times, dev):
        ran_here.append(Path(d).name)
        r = real(d, data, quantities, times, dev)
        if len(ran_here) == 1:  # meanwhile "another process" finishes the other three points
            for q in pts:
                if q.id != Path(d).name:
                    real(ws / "points" / q.id, q.data, quantities, times, dev)
        return r
    monkeypatch.setattr(study, "run_point", lane)
    import io

    log = io.StringIO()
    r = run_plan(ws, [2], "medium", device="cpu", studies=[(tiny, [2])], stream=log)
    assert len(ran_here) == 1, "a point done elsewhere was run again"
    assert (r.done, r.skipped_done, r.left, r.failed) == (1, 3, 0, 0)
    assert log.getvalue().count("done elsewhere, skipped") == 3


@pytest.mark.parametrize("limit", [0.05, 4.0])  # the limit during the scene's build, and during stepping
def test_a_point_cut_at_the_wall_limit_is_interrupted_and_resumed(tmp_path, tiny, limit):
    """--start-late starts a point whose estimate exceeds the time left; the limit stops it at a
    checkpoint (SIGTERM to this process) and the next call finishes it from there."""
    ws = tmp_path / "ws"
    long = Path(tiny).read_text().replace("run.duration=2400.0", "run.duration=36000.0").replace(
        "values = [2000.0, 20000.0]", "values = [2000.0]").replace("seeds = [1, 2]", "seeds = [1]")
    f = tmp_path / "long.toml"
    f.write_text(long.replace('name = "tiny"', 'name = "long"'))
    t0 = time.time()
    r = run_plan(ws, [2], "medium", device="cpu", wall_limit=limit, start_late=True, studies=[(str(f), [2])])
    assert r.interrupted == 1 and r.left == 1 and r.stopped == "wall limit"
    assert time.time() - t0 < 120
    st = json.loads(next(ws.glob("points/*/status.json")).read_text())
    assert st["state"] == "interrupted"
    r2 = run_plan(ws, [2], "medium", device="cpu", studies=[(str(f), [2])])
    assert r2.done == 1 and r2.left == 0
    assert json.loads(next(ws.glob("points/*/status.json")).read_text())["resumed"] is True


def test_pack_unpack_round_trip(tmp_path, tiny, capsys):
    import warpfilm as wf

    ws = tmp_path / "ws"
    run_plan(ws, [2], "medium", device="cpu", studies=[(tiny, [2])])
    # one point not done: it stays behind
    pd = sorted(ws.glob("points/*"))[0]
    (pd / "status.json").write_text(json.dumps({"state": "interrupted"}))
    paths = pack(ws, tmp_path / "out.tgz")
    assert paths == [tmp_path / "out.tgz"]
    names = tarfile.open(paths[0]).getnames()
    assert "ws/pack.json" in names and "ws/studies/tiny/points" in names
    assert not any(n.startswith(f"ws/points/{pd.name}") for n in names)
    assert sum(n.endswith("run.h5") for n in names) == 3
    dst = tmp_path / "here"
    res = unpack(paths, dst)
    assert res == {"added": 3, "kept": 0, "studies": ["tiny"]}
    for f in sorted(dst.glob("points/*/run.h5")):
        with wf.open_run(f) as a, wf.open_run(ws / "points" / f.parent.name / "run.h5") as b:
            fa, fb = a.frames, b.frames
            assert [x.time for x in fa] == [fb[0].time, fb[-1].time]  # the first and the last frame
            assert np.array_equal(fa[-1].cells["position"], fb[-1].cells["position"])
            assert a.checkpoint() is None
    # merging again keeps what is done; the table is written from the merged points
    assert unpack(paths, dst)["kept"] == 3
    from warpfilm.study import open_workspace, table_rows

    rows = table_rows(*open_workspace(dst / "studies" / "tiny"))
    assert sum(r["status"] == "done" for r in rows) == 3 * 5
    # the skeleton carries the records only
    sk = pack(ws, tmp_path / "skel.tgz", skeleton=True)
    assert not any(n.endswith("run.h5") for n in tarfile.open(sk[0]).getnames())


def test_pack_coarsens_to_fit_its_budget(tmp_path, tiny):
    ws = tmp_path / "ws"
    run_plan(ws, [2], "medium", device="cpu", studies=[(tiny, [2])])
    full = tarfile.open(pack(ws, tmp_path / "full.tgz")[0])
    runs = sum(m.size for m in full.getmembers() if m.name.endswith("run.h5"))
    rest = sum(m.size + 1536 for m in full.getmembers() if not m.name.endswith("run.h5"))
    assert runs > 0
    small = pack(ws, tmp_path / "a.tgz", max_mib=(rest + runs / 2) / 2**20)  # no room for all the run files
    assert not any(n.endswith("run.h5") for n in tarfile.open(small[0]).getnames())
    assert json.loads(tarfile.open(small[0]).extractfile("ws/pack.json").read())["level"] == "tables only, no run files"
    one = max(m.size for m in full.getmembers() if m.name.endswith("run.h5"))
    parts = pack(ws, tmp_path / "b.tgz", part_mib=(rest + one + 4096) / 2**20, max_mib=10)  # parts of a few files
    assert len(parts) > 1 and parts[1].name == "b.2.tgz"
    dst = tmp_path / "here"
    assert unpack(parts, dst)["added"] == 4
    assert len(list(dst.glob("points/*/run.h5"))) == 4


def test_cut_run_keeps_every_frame_when_asked(tmp_path, tiny):
    import warpfilm as wf

    ws = tmp_path / "ws"
    run_plan(ws, [2], "medium", device="cpu", studies=[(tiny, [2])])
    src = sorted(ws.glob("points/*/run.h5"))[0]
    info = cut_run(src, tmp_path / "all.h5", frames="all")
    with wf.open_run(tmp_path / "all.h5") as a, wf.open_run(src) as b:
        assert info["frames"] == len(b.frames) == len(a.frames) == 5
        for x, y in zip(a.frames, b.frames):
            assert x.time == y.time and np.array_equal(x.cells["director"], y.cells["director"])


def _fake_done(ws: Path, name: str, keep):
    """Points of built-in study ``name`` in reproduce workspace ``ws``, those for which
    ``keep(point)`` holds done with random observables at 0, 6 and 12 h."""
    from warpfilm.study import load_study

    init_workspace(ws, [name])
    st = load_study(name)
    rng = np.random.default_rng(0)
    for p in st.points:
        if not keep(p):
            continue
        d = ws / "points" / p.id
        d.mkdir(parents=True, exist_ok=True)
        (d / "status.json").write_text(json.dumps({"state": "done", "wall_s": 1.0}))
        rows = [{"time_h": t, "frame_time_h": t, **{c: float(rng.random()) for c in st.columns}} for t in (0, 6, 12)]
        (d / "observables.json").write_text(json.dumps(rows))
    return st


def test_report_marks_missing_points_and_says_the_size(tmp_path, capsys):
    ws = tmp_path / "ws"
    # claim 2 at paper size: 10 Pa and 100 Pa done (100 Pa with 2 of 3 seeds), the rest missing
    _fake_done(ws, "repro-claim2-paper", lambda p: p.values["gel.modulus"] == 10.0
               or (p.values["gel.modulus"] == 100.0 and p.seed != 33))
    assert main(["reproduce", "--report", str(tmp_path / "rep"), "--out", str(ws), "--claims", "2"]) == 0
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "### paper size" in md and "### medium size" in md
    assert "**`repro-claim2-paper`** (paper size; 5 of 18 runs done, at 12 h;" in md
    paper = md[md.index("**`repro-claim2-paper`**"):md.index("### medium size")]
    lines = {ln.split("|")[1].strip(): ln for ln in paper.splitlines() if ln.startswith("| ") and "seeds done" not in ln}
    assert len(lines) == 6
    assert "| 3 of 3 |" in lines["10"] and "missing" not in lines["10"] and " ± " in lines["10"]
    assert "| 2 of 3 |" in lines["100"] and " ± " in lines["100"]
    assert "| 0 of 3 | missing |" in lines["31.6"] and lines["10000"].count("missing") >= 7
    assert "contact_angle_deg" in md
    assert "**`dome-lens-medium`** (medium size; 0 of 18 runs done; from no workspace)" in md
    assert "![claim 2: repro_claim2_contact_angle](img/repro_claim2_contact_angle.png)" in md
    assert (tmp_path / "rep" / "img" / "repro_claim2_angle_time_paper.png").is_file()


def test_report_reads_the_cpu_size_tables(tmp_path):
    """benchmarks/results' CSV tables stand in for the CPU-size workspaces: the report's claim 2
    table repeats docs/reproduction.md's 9 h values (the re-run of 2026-12-25: height at 10 Pa)."""
    root = Path(__file__).resolve().parent.parent
    path = write_report({}, tmp_path / "rep", claims=[2],
                        tables={"dome-lens-medium": root / "benchmarks" / "results" / "study_dome-lens-medium.csv"})
    md = path.read_text()
    assert "**`dome-lens-medium`** (medium size; 18 of 18 runs done, at 9 h;" in md
    row = next(ln for ln in md.splitlines() if ln.startswith("| 10 | 3 of 3 |"))
    assert "6.36 ± 0.75" in [c.strip() for c in row.split("|")]


def test_reproduce_help_and_bad_input(capsys):
    with pytest.raises(SystemExit) as e:
        main(["reproduce", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--claims", "--size", "--wall-limit", "--plan", "--pack", "--unpack", "--report", "--device"):
        assert opt in out
    assert main(["reproduce", "--plan", "--claims", "12"]) == 2
    assert "--claims '12': '12' is not a claim" in capsys.readouterr().err
    assert main(["reproduce", "--wall-limit", "-5"]) == 2
    assert "--wall-limit -5.0 is not allowed" in capsys.readouterr().err


def test_processes_sharing_a_workspace_never_read_its_records_half_written(tmp_path):
    """Two `warpfilm reproduce` lanes over one workspace: each (re)writes reproduce.json and the
    study files while the other reads them (a lane once died with a JSON error there). Writers
    and readers in threads, many rounds: every read parses, and no study is dropped."""
    import threading

    from warpfilm.reproduce.run import init_workspace
    from warpfilm.study import open_workspace

    ws = tmp_path / "ws"
    init_workspace(ws, ["divisions-small"])
    errors, stop = [], threading.Event()

    def write(names):
        try:
            for _ in range(60):
                init_workspace(ws, names)
        except Exception as e:  # noqa: BLE001
            errors.append(e)

    def read():
        while not stop.is_set():
            try:
                json.loads((ws / "reproduce.json").read_text())
                open_workspace(ws / "studies" / "divisions-small")
            except Exception as e:  # noqa: BLE001
                errors.append(e)
                return

    readers = [threading.Thread(target=read) for _ in range(2)]
    writers = [threading.Thread(target=write, args=(n,)) for n in (["divisions-small"], ["divisions-small", "contact-law"])]
    for t in readers + writers:
        t.start()
    for t in writers:
        t.join()
    stop.set()
    for t in readers:
        t.join()
    assert not errors, errors[:3]
    assert json.loads((ws / "reproduce.json").read_text())["studies"] == ["contact-law", "divisions-small"]


def test_a_shard_takes_its_own_points_first_then_the_others_left(tmp_path, tiny, monkeypatch):
    """--shard i/N: every N-th point of the whole plan from the i-th first — the same share when
    the lane is started again after other lanes did some points (a restarted lane once took
    another's share and left points undone) — then the other shards' points not yet taken."""
    import io

    import warpfilm.study as study
    from warpfilm.study import load_study

    ws = tmp_path / "ws"
    real = study.run_point
    pts = [p.id for p in load_study(tiny).points]
    ran = []

    def record(d, *a):
        ran.append(Path(d).name)
        return real(d, *a)
    monkeypatch.setattr(study, "run_point", record)
    # another lane has done point 0 already: shard 1/2 still starts with points 1 and 3
    from warpfilm.reproduce.run import init_workspace

    init_workspace(ws, [tiny])
    st = load_study(tiny)
    real(ws / "points" / pts[0], st.points[0].data, st.quantities, st.times, "cpu")
    r = run_plan(ws, [2], "medium", device="cpu", studies=[(tiny, [2])], stream=io.StringIO(), shard=(1, 2))
    assert ran == [pts[1], pts[3], pts[2]], ran  # its own share (1, 3), then the other shard's left (2)
    assert (r.done, r.skipped_done, r.left) == (3, 1, 0)
