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
