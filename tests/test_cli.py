"""The command line writes a run file and refuses to overwrite it."""
import subprocess
import sys

import pytest
import tomllib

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


# --- issue 18: one-line errors, exit codes, devices, estimates, templates ---------------------------

FAST = ["--set", "run.stop_count=2"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A colony run of 2 cells (a few seconds), written through the command line."""
    out = tmp_path_factory.mktemp("cli") / "tiny.h5"
    r = run_cli("run", "colony", "--out", str(out), "--device", "cpu", "--quiet", *FAST)
    assert r.returncode == 0, r.stderr
    return out


def _one_line_error(r, *expect):
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and len(lines) == 1 and lines[0].startswith("warpfilm: "), r.stderr
    for e in expect:
        assert e in lines[0], (e, lines[0])
    return lines[0]


def test_version():
    import warpfilm as wf

    r = run_cli("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"warpfilm {wf.__version__}"


@pytest.mark.parametrize("args, expect", [
    (["run", "colony", "--device", "gpu"], ["--device 'gpu'", "devices present: cpu"]),
    (["run", "colony", "--device", "cuda:7"], ["--device 'cuda:7'", "devices present: cpu"]),
    (["run", "colony", "--device", "cpu", "--duration", "-5"], ["--duration = -5.0", "> 0 s"]),
    (["run", "colony", "--device", "cpu", "--duration", "0"], ["--duration = 0.0", "> 0 s"]),
    (["run", "colony", "--device", "cpu", "--set", "run.duration=0.0"], ["run.duration = 0.0", "> 0 s"]),
    (["run", "colony", "--device", "cpu", "--out", "nodir/a.h5"], ["--out nodir/a.h5", "folder nodir does not exist"]),
    (["run", "colony", "--device", "cpu", "--wall-limit", "0"], ["--wall-limit = 0.0"]),
    (["run", "colony", "--bogus"], ["unrecognized arguments: --bogus"]),
    (["frob"], ["invalid choice: 'frob'"]),
    (["resume", "none.h5", "--device", "cpu"], ["none.h5: no such run file"]),
    (["scenes", "--show", "nosuch"], ["scene 'nosuch' is neither a built-in scene"]),
])
def test_bad_input_is_one_warpfilm_line_and_exit_2(args, expect, tmp_path):
    if "cuda" in " ".join(args) or "gpu" in args:
        import warp as wp

        if wp.is_cuda_available():
            pytest.skip("this machine has a GPU")
    _one_line_error(subprocess.run([sys.executable, "-m", "warpfilm", *args], capture_output=True, text=True,
                                   timeout=120, cwd=tmp_path), *expect)


def test_outputs_into_folders_that_cannot_exist(tiny_run, tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("a file, so nothing can be created below it")
    _one_line_error(run_cli("render", str(tiny_run), "-o", str(tmp_path / "nodir" / "x.png")), "does not exist")
    _one_line_error(run_cli("render", str(tiny_run), "--movie", "-o", str(blocker / "m.gif")), "does not exist")
    _one_line_error(run_cli("export-vtk", str(tiny_run), str(blocker / "vtk")), "cannot create the folder")
    _one_line_error(run_cli("analyze", str(tiny_run), "-o", str(blocker / "an")), "cannot create the folder")
    _one_line_error(run_cli("resume", str(tiny_run), "--device", "cpu", "--duration", "10"),
                    "is not after the checkpoint")
    assert not (tmp_path / "nodir").exists()


def test_no_cuda_warning_on_device_cpu(tmp_path):
    r = run_cli("run", "colony", "--out", str(tmp_path / "a.h5"), "--device", "cpu", "--quiet", *FAST)
    assert r.returncode == 0, r.stderr
    assert "CUDA" not in r.stderr and "cuda" not in r.stderr.replace("cuda_", ""), r.stderr


def test_paper_size_gel_scene_on_a_cpu_needs_device_cpu(tmp_path):
    import warp as wp

    if wp.is_cuda_available():
        pytest.skip("this machine has a GPU: the default device is cuda:0")
    line = _one_line_error(run_cli("run", "g2", "--out", str(tmp_path / "g2.h5")), "pass --device cpu", " h on")
    assert "benchmarks/RESULTS.md" in line and not (tmp_path / "g2.h5").exists()
    line = _one_line_error(run_cli("run", "g2", "--set", 'gel.grading="off"', "--set", 'gel.active_region="off"',
                                   "--set", 'gel.fine_shape="ball"', "--out", str(tmp_path / "g2.h5")),
                           "pass --device cpu", "days")  # the uniform network


def test_check_prints_wall_time_per_device_from_the_benchmarks():
    r = run_cli("run", "g2", "--check", "--set", 'gel.grading="off"', "--set", 'gel.active_region="off"',
                "--set", 'gel.fine_shape="ball"')
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    cpu = next(ln for ln in lines if ln.strip().startswith("cpu "))
    gpu = next(ln for ln in lines if ln.strip().startswith("cuda "))
    assert "days" in cpu and "min" in gpu and "benchmarks/RESULTS.md" in r.stdout


def test_estimates_agree_with_the_measured_runs():
    """The estimate reproduces the measurements it is built from (benchmarks/RESULTS.md): G-II
    on an H100 ~24 min for 12 h, on the CPU ~3 s per step; g2-small 216.7 s and the colony's
    7.2 s of stepping on the CPU."""
    from warpfilm.runner import estimate_wall
    from warpfilm.scene import load_scene

    g2 = estimate_wall(load_scene("g2", ['gel.grading="off"', 'gel.active_region="off"', 'gel.fine_shape="ball"']))
    assert g2["steps"] == 120000 and 5.5e6 < g2["particles"] < 7e6
    assert 20 * 60 < g2["cuda"]["total_s"] < 30 * 60
    assert 2.5 < g2["cpu"]["step_s"] < 3.5 and 15 * 60 < g2["cpu"]["build_s"] < 25 * 60
    small = estimate_wall(load_scene("g2-small"))
    assert 216.7 / 1.5 < small["cpu"]["total_s"] < 216.7 * 1.5
    colony = estimate_wall(load_scene("colony"))
    assert 7.2 / 1.5 < colony["cpu"]["total_s"] < 7.2 * 1.5
    # the fast preset (global scheme): its solve's cost per step counts (the 7 h colony alone: 4.6 s
    # of stepping for 2100 steps, benchmarks/RESULTS.md §Globally implicit step); it did not before
    fast = estimate_wall(load_scene("colony", ['numerics.preset="fast"', "run.duration=25200.0"]))
    assert fast["steps"] == 2100 and 4.6 / 1.5 < fast["cpu"]["total_s"] < 4.6 * 1.5


def test_estimate_counts_the_active_region():
    """With the active region the estimate steps only the particles within R_act along the run:
    fewer on average than the network's, so the run is cheaper than with the region off, and the
    reference H100 estimate of the paper-size G-II 12 h is within 1.3x of the measured run
    (139.9 s in all with the region, 167.7 s without; benchmarks/RESULTS.md, Issue 36)."""
    from warpfilm.runner import estimate_wall
    from warpfilm.scene import load_scene

    ref = {"cpu": None, "cuda": None}
    ball = ['gel.fine_shape="ball"']  # the measured runs' fine region
    on = estimate_wall(load_scene("g2", ball), rates=ref)
    off = estimate_wall(load_scene("g2", [*ball, 'gel.active_region="off"']), rates=ref)
    assert on["particles"] == off["particles"] == pytest.approx(off["particles_stepped_mean"])
    assert 0.3 * on["particles"] < on["particles_stepped_mean"] < 0.9 * on["particles"]
    assert on["cpu"]["total_s"] < off["cpu"]["total_s"] and on["cuda"]["total_s"] < off["cuda"]["total_s"]
    assert 139.9 / 1.3 < on["cuda"]["total_s"] < 139.9 * 1.3
    assert 167.7 / 1.3 < off["cuda"]["total_s"] < 167.7 * 1.3
    swept = estimate_wall(load_scene("g2-small", ["gel.sweeps=4"]), rates=ref)  # the gel's work 4 times a step
    one = estimate_wall(load_scene("g2-small"), rates=ref)
    assert swept["particles_stepped_mean"] == one["particles_stepped_mean"]
    assert 2.5 * one["cpu"]["step_s"] < swept["cpu"]["step_s"] < 4.0 * one["cpu"]["step_s"]


def test_gel_scene_without_cell_gel_warns_naming_the_effect():
    eff = 'effects=["cell_contact", "growth", "substrate", "noise", "gel", "gel_substrate"]'
    r = run_cli("run", "g2-small", "--check", "--set", eff)
    assert r.returncode == 0, r.stderr
    warn = [ln for ln in r.stderr.splitlines() if ln.startswith("warpfilm: warning:")]
    assert len(warn) == 1 and "'cell_gel'" in warn[0] and "do not interact" in warn[0]
    r = run_cli("run", "g2-small", "--check")
    assert "warning" not in r.stderr


def test_scenes_show_prints_a_template_that_runs(tmp_path):
    from warpfilm.scene import load_scene

    r = run_cli("scenes", "--show", "g2-small")
    assert r.returncode == 0, r.stderr
    data = tomllib.loads(r.stdout)
    assert data["name"] == "g2-small" and "cell_gel" in data["effects"]
    (tmp_path / "my.toml").write_text(r.stdout)
    mine, ref = load_scene(str(tmp_path / "my.toml")), load_scene("g2-small")
    assert mine.params == ref.params and mine.effects == ref.effects and mine.box == ref.box
    r = run_cli("run", str(tmp_path / "my.toml"), "--check")
    assert r.returncode == 0 and "valid" in r.stdout, r.stderr


def test_params_lists_every_field():
    from warpfilm.params import SECTIONS, Parameters
    from warpfilm.scene import _RUN, _SEED
    from warpfilm.terms.registry import EFFECTS

    r = run_cli("params")
    assert r.returncode == 0, r.stderr
    names = {ln.split()[0] for ln in r.stdout.splitlines() if ln and not ln.startswith("#")}
    want = {f"run.{k}" for k in _RUN} | {f"seed.{k}" for k in _SEED} | {"box.lo", "box.hi", "effects", "name"}
    want |= {f"{s}.{k}" for s, sec in Parameters().to_dict().items() if s in SECTIONS for k in sec}
    assert want <= names, want - names
    for e in EFFECTS:
        assert f"effects: {e} " in r.stdout


def test_wall_limit_exit_code_and_the_resume_command(tmp_path):
    from warpfilm.runner import EXIT_WALL_LIMIT

    out = tmp_path / "w.h5"
    r = run_cli("run", "colony", "--out", str(out), "--device", "cpu", "--quiet", "--wall-limit", "1e-9",
                "--set", "run.stop_count=8")
    assert r.returncode == EXIT_WALL_LIMIT == 75, r.stderr
    assert f"continue with: warpfilm resume {out} --device cpu" in r.stderr
    r = run_cli("resume", str(out), "--device", "cpu", "--quiet")
    assert r.returncode == 0, r.stderr


def test_progress_to_a_pipe_is_periodic_lines(tmp_path):
    r = run_cli("run", "colony", "--out", str(tmp_path / "p.h5"), "--device", "cpu", "--progress-every", "0.3",
                "--set", "run.stop_count=48")
    assert r.returncode == 0, r.stderr
    assert "\r" not in r.stderr
    bars = [ln for ln in r.stderr.splitlines() if "%  t =" in ln]
    assert len(bars) >= 2 and bars[-1].lstrip().startswith("[") and "cells" in bars[-1], r.stderr


def test_run_reports_the_trust_region_hits(tmp_path):
    """The summary of a run counts the cell-steps the trust region limited (an accuracy hint),
    and says nothing when there were none."""
    def summary(cap):
        r = run_cli("run", "colony", "--out", str(tmp_path / f"c{cap}.h5"), "--duration", "9000", "--device", "cpu",
                    "--quiet", "--set", f"numerics.displacement_cap={cap}")
        assert r.returncode == 0, r.stderr
        return r.stderr
    tight = summary(1e-5)  # far below the motion per step of 2–4 cells pushing apart
    line = [x for x in tight.splitlines() if "trust region" in x]
    assert line and int(line[0].split(":")[1].split()[0]) > 1000
    assert "trust region" not in summary(0.0)  # off: nothing to report


def _subcommands():
    from warpfilm.cli import build_parser

    ap = build_parser()
    subs = [a for a in ap._actions if isinstance(a, __import__("argparse")._SubParsersAction)]
    return sorted(subs[0].choices) if subs else []


def test_the_parser_has_subcommands():
    assert {"run", "resume", "study", "analyze"} <= set(_subcommands())


@pytest.mark.parametrize("argv", [[]] + [[name] for name in _subcommands()], ids=lambda a: " ".join(a) or "top")
def test_help_of_every_subcommand_exits_0(argv, capsys):
    """`warpfilm --help` and each subcommand's --help print their text and exit 0 (a % in a help string
    once made the top-level help end in a traceback). New subcommands are covered without editing this."""
    from warpfilm.cli import main

    with pytest.raises(SystemExit) as e:
        main([*argv, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "usage:" in out and len(out) > 40


def test_run_summary_gives_the_trust_region_clip_rate(tmp_path):
    """Issue 39: the end-of-run summary gives the trust region's clip rate of the run's stepping
    (clipped cell-steps, per step, fraction of the cell-steps), from the device counter read at
    the end; a resume counts its own stepping and names the total since the start."""
    import re

    out = tmp_path / "c.h5"
    r = run_cli("run", "colony", "--out", str(out), "--duration", "7200", "--device", "cpu", "--quiet",
                "--set", "numerics.displacement_cap=1e-5", "--set", "run.frame_interval=3600")
    assert r.returncode == 0, r.stderr
    pat = (r"trust region \(numerics.displacement_cap = 1e-05 um\): (\d+) cell-steps clipped in this run's (\d+) steps "
           r"\(([\d.e+-]+) per step, ([\d.e+-]+)% of ([\d.e+-]+) cell-steps\)")
    m = re.search(pat, r.stderr)
    assert m, r.stderr
    n, steps, per, pct, cs = int(m[1]), int(m[2]), float(m[3]), float(m[4]), float(m[5])
    assert steps == 20000 and n > 1000
    assert abs(per - n / steps) <= 0.01 * per and abs(pct - 100 * n / cs) <= 0.01 * pct
    assert steps <= cs <= 4 * steps  # 1 -> 2-4 cells in two doubling times
    with wf.open_run(out) as run:
        assert run.frames[-1].capped == n
    r = run_cli("resume", str(out), "--duration", "9000", "--device", "cpu", "--quiet")
    assert r.returncode == 0, r.stderr
    m = re.search(pat + r"; (\d+) since the run's start", r.stderr)
    assert m and int(m[2]) == 5000 and int(m[6]) == n + int(m[1]), r.stderr
