"""`warpfilm study --in-process` (no Dask: one GPU machine, or where Dask is not installed) and
`--only` (a subset of the points now, the rest left): a point stopped by SIGTERM is recorded
*interrupted* at its checkpoint — not done with a partial run's observables — and the next
call resumes it. CPU, ~1 min."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from warpfilm.params import ParameterError
from warpfilm.study import load_study, read_status
from warpfilm.study.run import select_points

# colony runs to 8 cells (~3 h), Δt = 0.9 s, a frame (and checkpoint) every 10 min
LONGER = ["run.stop_count=8", "numerics.steps_per_doubling=4000.0", "run.frame_interval=600.0"]


def study_file(tmp_path, values=(300.0, 600.0), seeds=(1, 2)):
    p = tmp_path / "s.toml"
    sets = ", ".join(json.dumps(s) for s in LONGER)
    p.write_text(f'name = "s"\nscene = "colony"\nset = [{sets}]\nseeds = {list(seeds)}\n\n'
                 f'[[axis]]\nfield = "cell.shell_modulus"\nvalues = {json.dumps(list(values))}\n\n'
                 f'[observe]\nquantities = ["count", "radius"]\ntimes = "last"\n')
    return p


def test_only_selects_points_and_names_bad_selectors(tmp_path):
    st = load_study(study_file(tmp_path))
    sel = select_points(st.points, ["cell.shell_modulus=600"])
    assert len(sel) == 2 and all(p.values["cell.shell_modulus"] == 600.0 for p in sel)
    assert len(select_points(st.points, ["cell.shell_modulus=300,600.0"])) == 4
    with pytest.raises(ParameterError, match="not an axis of this study"):
        select_points(st.points, ["gel.modulus=10"])
    with pytest.raises(ParameterError, match="no point of the study matches"):
        select_points(st.points, ["cell.shell_modulus=450"])
    with pytest.raises(ParameterError, match="expected FIELD=VALUE"):
        select_points(st.points, ["cell.shell_modulus"])


def test_in_process_point_stopped_by_a_signal_is_interrupted_then_resumed(tmp_path):
    src, ws = study_file(tmp_path), tmp_path / "ws"
    cmd = [sys.executable, "-m", "warpfilm", "study", str(src), "--out", str(ws), "--in-process", "--device", "cpu",
           "--only", "cell.shell_modulus=300"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    from warpfilm.io import open_run

    victim, t0 = None, time.time()
    try:
        while victim is None and proc.poll() is None and time.time() - t0 < 120:
            time.sleep(0.1)
            for d in (ws / "points").glob("*") if (ws / "points").exists() else []:
                if read_status(d).get("state") == "running" and (d / "run.h5").exists():
                    try:
                        with open_run(d / "run.h5") as r:
                            nf = len(r.frames)
                    except Exception:  # noqa: BLE001 (being created)
                        continue
                    if nf >= 2:
                        proc.send_signal(signal.SIGTERM)
                        victim = d
                        break
        out = proc.communicate(timeout=120)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert victim is not None, "no point ran long enough to be stopped"
    assert "stopped by signal 15 at a checkpoint" in out and "the points not done stay left" in out
    s = read_status(victim)
    assert s["state"] == "interrupted" and not (victim / "observables.json").exists()
    states = {d.name: read_status(d).get("state", "left") for d in (ws / "points").glob("*")}
    assert "done" not in states.values()  # the signal stopped the loop: nothing after it ran
    # the next call resumes the interrupted point from its checkpoint and runs the selected rest
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env={**os.environ})
    assert res.returncode == 0, res.stdout + res.stderr
    s = read_status(victim)
    assert s["state"] == "done" and s["resumed"] is True and s["attempt"] == 2
    with open_run(victim / "run.h5") as r:
        assert r.frames[-1].count >= 8
    st = load_study(src)
    for p in st.points:  # --only: the 600 points were never started
        want = "done" if p.values["cell.shell_modulus"] == 300.0 else "left"
        assert read_status(ws / "points" / p.id).get("state", "left") == want


def test_done_points_of_other_code_are_named(tmp_path, monkeypatch):
    """A workspace resumed by a changed simulator keeps its done points (named by their scene) and
    says which code ran them."""
    import io

    import warpfilm.study.point as point
    from warpfilm.study.run import run_study

    monkeypatch.setattr(point, "_software", lambda: "warpfilm 9.9 (this)")  # not git's, which edits change
    _software = point._software

    src, ws = tmp_path / "s.toml", tmp_path / "ws"
    src.write_text('name = "s"\nscene = "colony"\nset = ["run.stop_count=2"]\nseeds = [1]\n\n'
                   '[[axis]]\nfield = "cell.shell_modulus"\nvalues = [300.0]\n\n'
                   '[observe]\nquantities = ["count"]\ntimes = "last"\n')
    run_study(str(src), str(ws), in_process=True, device="cpu", stream=io.StringIO())
    (pdir,) = (ws / "points").glob("*")
    st = json.loads((pdir / "status.json").read_text())
    assert st["state"] == "done" and st["software"] == _software()
    out = io.StringIO()
    run_study(str(ws), in_process=True, device="cpu", stream=out)
    assert "run by other code" not in out.getvalue()
    st["software"] = "warpfilm 0.0.1 (abc1234)"
    (pdir / "status.json").write_text(json.dumps(st))
    out = io.StringIO()
    run_study(str(ws), in_process=True, device="cpu", stream=out)
    text = out.getvalue()
    assert "0 to run" in text and "done points run by other code are kept (1 by warpfilm 0.0.1 (abc1234)" in text


def _one_point_study(tmp_path):
    src = tmp_path / "s.toml"
    src.write_text('name = "s"\nscene = "colony"\nset = ["run.stop_count=2"]\nseeds = [1]\n\n'
                   '[[axis]]\nfield = "cell.shell_modulus"\nvalues = [300.0]\n\n'
                   '[observe]\nquantities = ["count"]\ntimes = "last"\n')
    return src


def test_a_changed_default_is_a_new_point_and_the_old_one_is_stale(tmp_path, monkeypatch):
    """Issue 39: a point is named by its resolved scene (defaults filled in). When a default that
    the scene does not set changes (here numerics.displacement_cap 0.05 -> 0.04 um), the point
    gets a new id; the old directory is reported stale (with the field that changed), kept with
    its run file and marked, and the study runs the point again under its new id."""
    import copy
    import io

    from warpfilm.params import Parameters
    from warpfilm.study import read_table
    from warpfilm.study.run import run_study
    from warpfilm.study.workspace import format_status, open_workspace

    src, ws = _one_point_study(tmp_path), tmp_path / "ws"
    run_study(str(src), str(ws), in_process=True, device="cpu", stream=io.StringIO())
    (old,) = (ws / "points").glob("*")
    p0 = load_study(src).points[0]
    assert old.name == p0.id and json.loads((old / "resolved.json").read_text())["id"] == p0.id

    orig = Parameters.from_dict.__func__

    def from_dict(cls, d):  # the same scene, a changed default of a field it does not set
        d = copy.deepcopy(d)
        d.setdefault("numerics", {}).setdefault("displacement_cap", 0.04)
        return orig(cls, d)

    monkeypatch.setattr(Parameters, "from_dict", classmethod(from_dict))
    _, st = open_workspace(ws)
    p1 = st.points[0]
    assert p1.data_id == p0.data_id and p1.id != p0.id  # same scene as written, a new point
    text = format_status(ws, st)
    assert "left" in text and f"{old.name}  stale (done) -> {p1.id}" in text, text
    assert "numerics.displacement_cap: 0.05 -> 0.04" in text, text
    out = io.StringIO()
    res = run_study(str(ws), in_process=True, device="cpu", stream=out)
    assert (res.submitted, res.done) == (1, 1), out.getvalue()
    assert "1 old points no longer match" in out.getvalue() and old.name in out.getvalue()
    assert (old / "run.h5").is_file() and read_status(old)["state"] == "done"  # kept, not deleted
    assert json.loads((old / "stale.json").read_text())["replaced_by"] == p1.id
    assert read_status(ws / "points" / p1.id)["state"] == "done"
    tab, _ = read_table(ws)
    assert set(tab["run_id"]) == {p1.id}


def test_an_older_workspace_is_matched_once_by_recomputing(tmp_path):
    """A workspace from before issue 39 named its points by the scene as written (data_id) and has
    no resolved.json: its done point is read as done (the table and --status find it by
    recomputing its resolved scene from its run file), the next study renames it to its id
    without running it, and an old directory that cannot be matched is reported stale, kept."""
    import io

    from warpfilm.study import read_table
    from warpfilm.study.run import run_study
    from warpfilm.study.table import table_rows
    from warpfilm.study.workspace import open_workspace, stale_points, status_table

    src, ws = _one_point_study(tmp_path), tmp_path / "ws"
    run_study(str(src), str(ws), in_process=True, device="cpu", stream=io.StringIO())
    p = load_study(src).points[0]
    legacy = ws / "points" / p.data_id
    assert p.data_id != p.id
    (ws / "points" / p.id).rename(legacy)
    (legacy / "resolved.json").unlink()
    orphan = ws / "points" / "0123456789ab"
    orphan.mkdir()
    (orphan / "status.json").write_text(json.dumps({"state": "done", "id": orphan.name}))
    _, st = open_workspace(ws)
    (row,) = status_table(ws, st)
    assert row["state"] == "done" and row["dir"] == legacy
    assert [r["status"] for r in table_rows(ws, st)] == ["done"]
    assert [s["dir"] for s in stale_points(ws, st)] == [orphan]
    out = io.StringIO()
    res = run_study(str(ws), in_process=True, device="cpu", stream=out)
    assert res.submitted == 0 and res.done == 1, out.getvalue()
    assert not legacy.exists() and (ws / "points" / p.id / "run.h5").is_file()
    assert json.loads((ws / "points" / p.id / "resolved.json").read_text())["id"] == p.id
    assert orphan.is_dir() and (orphan / "stale.json").is_file() and "no record of its resolved scene" in out.getvalue()
    tab, _ = read_table(ws)
    assert set(tab["run_id"]) == {p.id}
