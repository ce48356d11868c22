"""The command line writes a run file and refuses to overwrite it."""
import subprocess
import sys

import warpfilm as wf


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "warpfilm", *args], capture_output=True, text=True, timeout=600)


def test_run_writes_frames_and_refuses_overwrite(tmp_path):
    out = tmp_path / "r.h5"
    r = run_cli("run", "colony", "--out", str(out), "--duration", "7200", "--device", "cpu", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "cell-steps/s" in r.stderr and "relaxation time" in r.stderr
    run = wf.open_run(out)
    fr = run.frames
    assert len(fr) == 5 and abs(fr[-1].time - 7200) < 1
    c = fr[-1].cells
    assert {"position", "director", "length", "radius", "id"} <= set(c)
    assert run.parameters["cell"]["radius"] == 0.8
    run.close()
    r = run_cli("run", "colony", "--out", str(out), "--duration", "10", "--device", "cpu", "--quiet")
    assert r.returncode == 2 and "exists" in r.stderr


def test_bad_override_is_one_line_without_traceback(tmp_path):
    r = run_cli("run", "colony", "--out", str(tmp_path / "x.h5"), "--set", "cell.radius=-1")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "cell.radius = -1.0 is out of range" in r.stderr


def test_scenes_lists_colony():
    r = run_cli("scenes")
    assert r.returncode == 0 and "colony" in r.stdout
