"""Run files: crash safety under SIGKILL, checkpoints and bit-identical resume, the reader."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import warpfilm as wf
from warpfilm.runner import resume, start
from warpfilm.scene import load_scene

#: a G-II scene small enough to write many frames in seconds (about 3000 gel particles)
GEL = ["box.lo=[-9.0, -9.0, 0.0]", "box.hi=[9.0, 9.0, 8.0]", "run.frame_interval=90.0", "run.stop_count=64"]


def _same_frames(a, b, upto=None):
    fa, fb = a.frames, b.frames
    assert len(fa) == len(fb)
    for x, y in list(zip(fa, fb))[:upto]:
        assert x.time == y.time and x.count == y.count and x.step == y.step
        cx, cy = x.cells, y.cells
        for k in cx:
            assert np.array_equal(cx[k], cy[k]), (k, x)
        if x.gel is not None or y.gel is not None:
            assert np.array_equal(x.gel["position"], y.gel["position"]), x


def _consistent(path):
    """Every committed frame is whole: rows, times, gel slabs."""
    with wf.open_run(path) as run:
        fr = run.frames
        t = [f.time for f in fr]
        assert t == sorted(t) and len(set(t)) == len(t)
        for f in fr:
            c = f.cells
            assert all(v.shape[0] == f.count for v in c.values())
            assert np.all(np.isfinite(c["position"]))
            assert f.gel is None or f.gel["position"].shape[1] == 3
        return len(fr)


def test_resume_is_bit_identical_on_cpu(tmp_path):
    """Run 4 h straight; run 2 h, resume to 4 h: every frame equal bit for bit."""
    ov = ["run.stop_count=64", "run.frame_interval=1800.0"]
    start(load_scene("colony", ov), tmp_path / "a.h5", device="cpu", duration=14400, progress=False)
    start(load_scene("colony", ov), tmp_path / "b.h5", device="cpu", duration=7200, progress=False)
    resume(tmp_path / "b.h5", device="cpu", duration=14400, progress=False)
    with wf.open_run(tmp_path / "a.h5") as a, wf.open_run(tmp_path / "b.h5") as b:
        _same_frames(a, b)
        assert a.frames[-1].count >= 8
        assert b.settings["duration"] == 14400
    # a wall limit stops at a host check between frames, with a checkpoint there; resuming
    # (again under a wall limit, then to the end) gives the same frames
    st = start(load_scene("colony", ov), tmp_path / "c.h5", device="cpu", duration=14400, progress=False,
               wall_limit=1e-9)
    assert st["wall_limited"] and 0 < st["steps"] < 14400 / 0.36
    with wf.open_run(tmp_path / "c.h5") as c:
        ck = c.checkpoint()
        assert ck["ints"]["step"] == st["steps"] and ck["ints"]["step"] % 5000 != 0 and ck["frame"] == 1
    st2 = resume(tmp_path / "c.h5", device="cpu", progress=False, wall_limit=1e-9)
    assert st2["wall_limited"]
    st3 = resume(tmp_path / "c.h5", device="cpu", progress=False)
    assert not st3["wall_limited"]
    with wf.open_run(tmp_path / "a.h5") as a, wf.open_run(tmp_path / "c.h5") as c:
        _same_frames(a, c)


def _launch(out, duration, extra=()):
    cmd = [sys.executable, "-m", "warpfilm", "run", "g2-small", "--out", str(out), "--device", "cpu", "--quiet",
           "--duration", str(duration)]
    for s in GEL + list(extra):
        cmd += ["--set", s]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_frames(out, n, proc, timeout=300):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            raise AssertionError(f"run ended early: {proc.stderr.read()}")
        if out.exists():
            try:
                with wf.open_run(out) as r:
                    if len(r.frames) >= n:
                        return
            except (ValueError, OSError, KeyError):
                pass
        time.sleep(0.05)
    raise AssertionError("no frames appeared")


def test_sigkill_at_random_moments_leaves_readable_files(tmp_path):
    """A real run killed with SIGKILL at random moments after its first frame: the file opens
    (also for a reader while it is written), every committed frame is whole, and a resume
    from it reproduces the uninterrupted run bit for bit."""
    duration = 3600.0
    ref = tmp_path / "ref.h5"
    p = _launch(ref, duration)
    assert p.wait(timeout=600) == 0, p.stderr.read()
    nref = _consistent(ref)
    assert nref == 41
    rng = np.random.default_rng(5)
    counts = []
    for k in range(4):
        out = tmp_path / f"k{k}.h5"
        p = _launch(out, duration)
        _wait_frames(out, 1, p)
        time.sleep(float(rng.uniform(0.0, 2.2)))
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
        counts.append(_consistent(out))
    assert min(counts) >= 1 and max(counts) < nref  # killed mid-run, each time at a different frame
    out = tmp_path / "k0.h5"
    resume(out, device="cpu", progress=False)
    with wf.open_run(ref) as a, wf.open_run(out) as b:
        _same_frames(a, b)
    # SIGTERM (a batch queue's warning) stops at the next host check with a checkpoint there
    out = tmp_path / "term.h5"
    p = _launch(out, duration)
    _wait_frames(out, 2, p)
    os.kill(p.pid, signal.SIGTERM)
    assert p.wait(timeout=60) == 128 + signal.SIGTERM
    assert "SIGTERM: stopped at t" in p.stderr.read()
    with wf.open_run(out) as r:
        ck, last = r.checkpoint(), r.frames[-1]
        assert ck["frame"] == len(r.frames) and ck["ints"]["step"] >= last.step and len(r.frames) < nref
    resume(out, device="cpu", progress=False)
    with wf.open_run(ref) as a, wf.open_run(out) as b:
        _same_frames(a, b)


def test_reader_api_and_scene_as_run(tmp_path):
    scene = load_scene("g2-small", GEL + ["gel.modulus=2000.0"])
    start(scene, tmp_path / "r.h5", device="cpu", duration=180.0, progress=False)
    run = wf.open_run(tmp_path / "r.h5")
    fr = run.frames
    assert len(fr) == 3 and fr[1].time == pytest.approx(90.0)
    c = fr[-1].cells
    assert c["position"].shape == (1, 3) and c["director"].shape == (1, 3)
    assert c["length"].shape == c["radius"].shape == c["id"].shape == (1,)
    assert fr[-1].gel["position"].ndim == 2
    assert run.scene.params.gel.modulus == 2000.0 and run.scene.name == "g2-small"
    assert "gel" in run.effects and run.attrs["software_version"] == wf.__version__
    run.close()


def test_cli_resume_of_finished_run_and_of_missing_file(tmp_path):
    from test_cli import run_cli

    out = tmp_path / "c.h5"
    r = run_cli("run", "colony", "--out", str(out), "--duration", "600", "--device", "cpu", "--quiet")
    assert r.returncode == 0, r.stderr
    r = run_cli("resume", str(out), "--device", "cpu", "--quiet", "--duration", "1200")
    assert r.returncode == 0 and "from t = 0.167 h" in r.stderr, r.stderr
    with wf.open_run(out) as run:
        assert run.frames[-1].time == pytest.approx(1200.0, abs=0.5)
    r = run_cli("resume", str(tmp_path / "none.h5"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
