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
    _wait_frames(ref, 1, p)
    t0 = time.time()
    assert p.wait(timeout=600) == 0, p.stderr.read()
    tail = time.time() - t0  # this machine's wall time from the first frame to the run's end
    nref = _consistent(ref)
    assert nref == 41
    rng = np.random.default_rng(5)
    counts = []
    for k in range(4):
        frac = float(rng.uniform(0.05, 0.6))
        for _ in range(4):  # a run that ended before the kill (a machine faster now) is tried sooner
            out = tmp_path / f"k{k}.h5"
            out.unlink(missing_ok=True)
            p = _launch(out, duration)
            _wait_frames(out, 1, p)
            # a moment inside the run on any machine: a fraction of its own measured tail
            time.sleep(frac * tail)
            ended = p.poll() is not None  # reaped if it ended: then there is nothing to kill
            if not ended:
                os.kill(p.pid, signal.SIGKILL)  # not reaped until wait(): the pid is still its own
            p.wait()
            if not ended and _consistent(out) < nref:  # killed before its last frame (a loaded machine
                break  # can be past it while the process is still closing)
            frac *= 0.5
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
    err = p.stderr.read()
    assert "SIGTERM: stopped at t" in err and f"continue with: warpfilm resume {out} --device cpu" in err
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


# --- issue 18: files that are not whole run files, and the writer lock ----------------------------

def _bad_files(tmp_path):
    """A complete run file and the broken ones a user meets: truncated (first 4 KB, first half),
    not HDF5, another program's HDF5, a newer format version."""
    import h5py

    good = tmp_path / "good.h5"
    start(load_scene("colony", ["run.stop_count=2"]), good, device="cpu", progress=False)
    data = good.read_bytes()
    files = {"truncated-4k": data[:4096], "truncated-half": data[: len(data) // 2], "not-hdf5": b"hello\n" * 50}
    for name, b in files.items():
        (tmp_path / f"{name}.h5").write_bytes(b)
    with h5py.File(tmp_path / "foreign.h5", "w", libver="latest") as f:
        f["x"] = np.arange(3)
    with h5py.File(tmp_path / "newer.h5", "w", libver="latest") as f:
        f.attrs["format"] = "warpfilm-run"
        f.attrs["format_version"] = 99
        f.attrs["software_version"] = "9.9"
    expect = {"truncated-4k": "is truncated: 4096 bytes on disk", "truncated-half": "is truncated",
              "not-hdf5": "not an HDF5 file", "foreign": "is not a warpfilm run file",
              "newer": "has run-file format 99"}
    return good, {tmp_path / f"{k}.h5": v for k, v in expect.items()}


def test_broken_run_files_fail_in_one_line_within_seconds(tmp_path):
    """open_run, render, analyze, export-vtk and resume on each broken file: one line naming it,
    within seconds (a subprocess timeout turns a hang, as the SWMR open of a truncated file
    used to, into a failure)."""
    good, bad = _bad_files(tmp_path)
    code = ("import sys, time, warpfilm as wf\n"
            "for p in sys.argv[1:]:\n"
            "    t = time.time()\n"
            "    try:\n"
            "        wf.open_run(p); print('OPENED', p)\n"
            "    except wf.io.RunFileError as e:\n"
            "        print(f'{time.time() - t:.2f}', e)\n")
    r = subprocess.run([sys.executable, "-c", code, *map(str, bad)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == len(bad)
    for (path, expect), ln in zip(bad.items(), lines):
        secs, msg = ln.split(" ", 1)
        assert msg.startswith(str(path)) and expect in msg and float(secs) < 2.0, ln

    def one_line(args):
        r = subprocess.run([sys.executable, "-m", "warpfilm", *args], capture_output=True, text=True, timeout=60,
                           cwd=tmp_path)
        lines = [x for x in r.stderr.splitlines() if x.strip()]
        assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("warpfilm: "), (args, r.stderr)
        return lines[0]

    for path, expect in bad.items():
        assert expect in one_line(["render", str(path), "-o", "x.png"])
    t4k = next(iter(bad))
    for args in (["analyze", str(t4k), "-o", "an"], ["export-vtk", str(t4k), "vtk"],
                 ["resume", str(t4k), "--device", "cpu"]):
        assert "is truncated" in one_line(args)
    with wf.open_run(good) as run:  # while a complete file opens
        assert len(run.frames) >= 2


def test_writer_lock_refuses_a_second_writer_and_recognises_a_stale_one(tmp_path):
    from test_cli import run_cli

    from warpfilm.lock import WriterLock, lock_path

    out = tmp_path / "live.h5"
    p = subprocess.Popen([sys.executable, "-m", "warpfilm", "run", "colony", "--out", str(out), "--device", "cpu",
                          "--quiet", "--duration", "360000", "--set", "run.stop_count=100000"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _wait_frames(out, 1, p)
        assert json_pid(lock_path(out)) == p.pid
        for args in (["resume", str(out), "--device", "cpu"],
                     ["run", "colony", "--out", str(out), "--overwrite", "--device", "cpu"]):
            r = run_cli(*args)
            assert r.returncode == 2 and f"is being written by pid {p.pid} on host" in r.stderr, r.stderr
            assert f"delete {lock_path(out)}" in r.stderr and "Traceback" not in r.stderr
        with pytest.raises(wf.lock.RunLocked, match=f"pid {p.pid}"):
            WriterLock(out).acquire()
        with wf.open_run(out) as run:  # readers are not locked out
            assert len(run.frames) >= 1
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
    assert lock_path(out).exists()  # a killed writer leaves its lock ...
    r = run_cli("resume", str(out), "--device", "cpu", "--quiet", "--wall-limit", "0.5")
    assert r.returncode == 75, r.stderr  # ... which the next writer recognises as stale
    assert f"removed the stale writer lock {lock_path(out)}: pid {p.pid}" in r.stderr and "no longer runs" in r.stderr
    assert not lock_path(out).exists()  # released at the end
    _consistent(out)


def test_writer_lock_recognises_a_killed_unreaped_writer(tmp_path):
    """A writer killed but not yet reaped by its parent (a zombie) still answers kill(pid, 0):
    its lock is stale all the same."""
    import json
    import socket

    from warpfilm.lock import WriterLock, _proc_start, lock_path

    out = tmp_path / "z.h5"
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    start = _proc_start(p.pid)
    lock_path(out).write_text(json.dumps({"host": socket.gethostname(), "pid": p.pid, "start": start,
                                          "since": "now", "command": "a writer"}))
    with pytest.raises(wf.lock.RunLocked, match=f"pid {p.pid}"):  # alive: refused
        WriterLock(out).acquire()
    os.kill(p.pid, signal.SIGKILL)
    for _ in range(200):  # not reaped (no wait()): the process stays a zombie
        with open(f"/proc/{p.pid}/stat") as fh:
            if fh.read().rsplit(")", 1)[1].split()[0] == "Z":
                break
        time.sleep(0.01)
    lk = WriterLock(out).acquire()
    try:
        assert lk.note is not None and "zombie" in lk.note
    finally:
        lk.release()
        p.wait()


def json_pid(path):
    import json

    return json.loads(path.read_text())["pid"]


def test_frames_record_the_trust_region_count(tmp_path):
    """Each frame carries the cell-steps the trust region limited so far (non-decreasing, the
    last equal to the run's counter)."""
    scene = load_scene("colony", ["run.stop_count=40", "numerics.displacement_cap=0.002"])
    stats = start(scene, tmp_path / "c.h5", device="cpu", progress=False)
    with wf.open_run(tmp_path / "c.h5") as run:
        capped = [f.capped for f in run.frames]
    assert capped[0] == 0 and all(b >= a for a, b in zip(capped, capped[1:]))
    assert capped[-1] == stats["capped"] > 0


def test_last_frame_carries_the_gel_observables_when_gel_every_does_not_divide_the_frames(tmp_path):
    """Issue 39: gel_every = 3 with 6 frames (0 … 5; 5 is not a multiple of 3): the run's last
    frame stores the gel, so the study's gel observable at the run's end is finite (NaN when
    the last frame went without the gel); the frames between the gel_every-th carry none."""
    from warpfilm.study.point import observe_run

    ov = ["box.lo=[-9.0, -9.0, 0.0]", "box.hi=[9.0, 9.0, 8.0]", "run.frame_interval=180.0", "run.gel_every=3"]
    start(load_scene("g2-small", ov), tmp_path / "g.h5", device="cpu", duration=900.0, progress=False)
    with wf.open_run(tmp_path / "g.h5") as run:
        assert [f.gel is not None for f in run.frames] == [True, False, False, True, False, True]
        for times in ("last", [900.0]):
            (row,) = observe_run(run, ["gel_displacement"], times)
            assert np.isfinite(row["gel_displacement_um"]), (times, row)
