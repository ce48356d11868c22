"""benchmarks/reproduction.py (docs/reproduction.md's figures; a wrapper over
warpfilm.reproduce.figures): without any workspace it says
what to run for every claim and exits 0; with a (synthetic) workspace it draws that claim's
figure from the study table. No simulation runs here."""
import importlib.util
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _script():
    spec = importlib.util.spec_from_file_location("reproduction", ROOT / "benchmarks" / "reproduction.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_without_workspaces_it_names_what_to_run_and_exits_0(tmp_path, monkeypatch, capsys):
    repro = _script()
    monkeypatch.chdir(tmp_path)  # the default root, studies/, is relative to the current directory
    assert repro.main([]) == 0
    out = capsys.readouterr().out
    for claim, (_, names, _) in repro.CLAIMS.items():
        assert f"claim {claim} (" in out
        for n in names:
            if n.startswith("repro-"):  # the reproduce command's paper-size studies
                assert f"no workspace studies/{n}: run `warpfilm reproduce --claims {claim}` (study {n})" in out
            else:
                assert f"no workspace studies/{n}: run `warpfilm study {n} --out studies/{n}`" in out
    assert "0 figure(s) written" in out
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_a_finished_workspace_gives_its_figure(tmp_path, capsys):
    """A workspace laid out as the study runner leaves it (study.toml, study.json, per point
    status.json and observables.json; no run files) gives claim 4's figure and numbers."""
    from warpfilm.study import builtin_studies, load_study

    repro = _script()
    name = "adhesion-onoff"
    st = load_study(name)
    ws = tmp_path / "studies" / name
    (ws / "points").mkdir(parents=True)
    (ws / "study.toml").write_text(builtin_studies()[name].read_text())
    (ws / "study.json").write_text(json.dumps({"source": name, "base_dir": None, "name": name}))
    rng = np.random.default_rng(0)
    for p in st.points:
        d = ws / "points" / p.id
        d.mkdir()
        (d / "status.json").write_text(json.dumps({"state": "done", "wall_s": 1.0}))
        rows = [{"time_h": t, "frame_time_h": t, **{c: float(rng.random()) for c in st.columns}} for t in (0.0, 6.0, 12.0)]
        (d / "observables.json").write_text(json.dumps(rows))
    img = tmp_path / "img"
    assert repro.main(["--root", str(tmp_path / "studies"), "--out", str(img), "--claims", "4", "9"]) == 0
    out = capsys.readouterr().out
    assert "9 of 9 points done" in out and "mean per-cell τ_eq at 12 h" in out
    assert [f.name for f in img.iterdir()] == ["repro_claim4_boundary_tau.png"]


def _synthetic_workspace(root: Path, name: str, times=(0.0, 6.0, 12.0), seed=0):
    """A workspace of built-in study ``name`` laid out as the runner leaves it, every point done
    with random observables (counts rising with time) and no run files."""
    from warpfilm.study import builtin_studies, load_study

    st = load_study(name)
    ws = root / name
    (ws / "points").mkdir(parents=True)
    (ws / "study.toml").write_text(builtin_studies()[name].read_text())
    (ws / "study.json").write_text(json.dumps({"source": name, "base_dir": None, "name": name}))
    rng = np.random.default_rng(seed)
    for p in st.points:
        d = ws / "points" / p.id
        d.mkdir()
        (d / "status.json").write_text(json.dumps({"state": "done", "wall_s": 1.0}))
        rows = [{"time_h": t, "frame_time_h": t, **{c: float(rng.random()) for c in st.columns},
                 "count": float(2 ** t)} for t in times]
        (d / "observables.json").write_text(json.dumps(rows))
    return st


def test_the_cpu_size_dome_lens_study_feeds_claims_1_and_2(tmp_path, capsys):
    """dome-lens-medium alone (no paper-size workspace) draws claim 1's phases from its 1 kPa
    points and claim 2's contact angle from all, with the stiff-minus-soft difference printed;
    claim 3 looks for its run files."""
    repro = _script()
    st = _synthetic_workspace(tmp_path / "studies", "dome-lens-medium", times=(0.0, 4.5, 9.0))
    assert len(st.points) == 18 and sorted({p.values["gel.modulus"] for p in st.points}) == [10.0, 31.6, 100.0, 316.2,
                                                                                          1000.0, 10000.0]
    img = tmp_path / "img"
    assert repro.main(["--root", str(tmp_path / "studies"), "--out", str(img), "--claims", "1", "2", "3"]) == 0
    out = capsys.readouterr().out
    assert "18 of 18 points done" in out
    assert "G-II in gel (graded, 9 h, fast preset), 1 kPa: N at the first frame with a vertical cell" in out
    assert "dome-lens-medium, contact angle 10000 Pa − softer (Welch 95%): − 10 Pa: " in out and "; − 100 Pa: " in out
    assert "(n = 3)" in out
    assert "no run files with stress" in out  # claim 3 reads the run files, which this workspace lacks
    assert sorted(f.name for f in img.iterdir()) == ["repro_claim1_g2_phases.png", "repro_claim2_angle_time.png",
                                                     "repro_claim2_contact_angle.png"]


def test_the_sigma_study_draws_one_curve_per_substrate_adhesion(tmp_path, capsys):
    """dome-lens-sigma-medium (Σ₀ 10 and 50 pN/µm) adds one contact-angle curve per Σ₀ to claim 2's
    figure, each with its stiff-minus-soft differences."""
    repro = _script()
    st = _synthetic_workspace(tmp_path / "studies", "dome-lens-sigma-medium", times=(0.0, 4.5, 9.0))
    assert len(st.points) == 24 and {p.values["substrate.adhesion"] for p in st.points} == {10.0, 50.0}
    img = tmp_path / "img"
    assert repro.main(["--root", str(tmp_path / "studies"), "--out", str(img), "--claims", "2"]) == 0
    out = capsys.readouterr().out
    for s0 in (10, 50):
        assert f"dome-lens-sigma-medium, Σ₀ = {s0} pN/µm, contact angle [deg] at 9 h: 10 Pa: " in out
        assert f"dome-lens-sigma-medium, Σ₀ = {s0} pN/µm, contact angle 10000 Pa − softer (Welch 95%): − 10 Pa" in out
    assert [f.name for f in img.iterdir()] == ["repro_claim2_contact_angle.png"]


def test_divisions_small_feeds_claims_9_and_10(tmp_path, capsys):
    """divisions-small: claim 10's CPU-size figure from the table; claim 9 follows the run files'
    division events (none in this synthetic workspace, which it says)."""
    repro = _script()
    st = _synthetic_workspace(tmp_path / "studies", "divisions-small", times=(0.0, 3.0, 6.0))
    assert {p.values["variant"] for p in st.points} == {"point", "line"} and len(st.points) == 6
    img = tmp_path / "img"
    assert repro.main(["--root", str(tmp_path / "studies"), "--out", str(img), "--claims", "9", "10"]) == 0
    out = capsys.readouterr().out
    assert "no run files with divisions to follow" in out
    assert "divisions-small line − point: vertical fraction" in out
    assert [f.name for f in img.iterdir()] == ["repro_claim10_contact_law_small.png"]


def test_the_cpu_size_adhesion_and_patterned_studies_feed_claims_4_6_8(tmp_path, capsys):
    """adhesion-onoff-medium and patterned-gel-medium alone (no paper-size workspace) give claims
    4, 6 and 8 their CPU-size figures (suffix _medium), with the off − on and cylinder − uniform
    differences printed; the bleb needs the run files, which these workspaces lack."""
    repro = _script()
    a = _synthetic_workspace(tmp_path / "studies", "adhesion-onoff-medium", times=(0.0, 4.5, 9.0))
    p = _synthetic_workspace(tmp_path / "studies", "patterned-gel-medium", times=(0.0, 4.5, 9.0), seed=1)
    assert {q.values["variant"] for q in a.points} == {"off", "Gamma 50"} and len(a.points) == 6
    assert {q.values["variant"] for q in p.points} == {"uniform 20 kPa", "uniform 2 kPa", "soft cylinder"}
    cyl = [q.data["gel"]["soft_cylinder_radius"] for q in p.points if "patterned_stiffness" in q.data["effects"]]
    assert cyl == [10.0] * 3
    img = tmp_path / "img"
    assert repro.main(["--root", str(tmp_path / "studies"), "--out", str(img), "--claims", "4", "6", "8"]) == 0
    out = capsys.readouterr().out
    assert "adhesion-onoff-medium off − Gamma 50 (Welch 95%): boundary τ_vm" in out
    assert "patterned-gel-medium soft cylinder − uniform 20 kPa (Welch 95%): bleb" in out
    assert "vertical fraction n/a (n = 0)" not in out and "(n = 3)" in out
    assert sorted(f.name for f in img.iterdir()) == ["repro_claim4_boundary_tau_medium.png",
                                                     "repro_claim6_alignment_medium.png",
                                                     "repro_claim8_patterned_medium.png"]


def test_the_cpu_size_g1_studies_feed_claim_5(tmp_path, capsys):
    """adhesion-medium and shell-modulus-medium (G-I in the source's box) give claim 5's CPU-size
    figure with S_b and d against Γ and E₀ and their differences; claim 3 takes adhesion-medium's
    Γ = 50 points as its G-I case (and says their run files are missing)."""
    repro = _script()
    a = _synthetic_workspace(tmp_path / "studies", "adhesion-medium", times=(0.0, 4.5, 9.0))
    e = _synthetic_workspace(tmp_path / "studies", "shell-modulus-medium", times=(0.0, 4.5, 9.0), seed=2)
    assert sorted({p.values["gel.cell_adhesion"] for p in a.points}) == [0.0, 50.0, 200.0] and len(a.points) == 9
    assert sorted({p.values["cell.shell_modulus"] for p in e.points}) == [100.0, 5000.0] and len(e.points) == 6
    img = tmp_path / "img"
    assert repro.main(["--root", str(tmp_path / "studies"), "--out", str(img), "--claims", "3", "5"]) == 0
    out = capsys.readouterr().out
    assert "adhesion-medium S_b against Γ: 0: " in out and "adhesion-medium d [µm] Γ = 200 − Γ = 0 (Welch 95%)" in out
    assert "shell-modulus-medium d against E₀: 100 Pa: " in out and "d(E₀ = 5000) / d(E₀ = 100) = " in out
    assert "no run files with stress" in out
    assert [f.name for f in img.iterdir()] == ["repro_claim5_boundary_layer_medium.png"]


def test_the_cpu_size_compression_study_feeds_claim_7(tmp_path, capsys):
    """lateral-compression-medium (t₀ = 6 h, recorded to t₀ + 3 T_double) gives claim 7's CPU-size
    figure, the compressed-minus-control differences read at (t − t₀)/T_double from its own t₀."""
    repro = _script()
    times = tuple(np.round(np.arange(0.0, 9.0 + 1e-9, 0.1), 1))
    st = _synthetic_workspace(tmp_path / "studies", "lateral-compression-medium", times=times)
    assert {p.data["compression"]["start"] for p in st.points} == {21600.0} and len(st.points) == 9
    assert {p.data["compression"]["interior"] for p in st.points} == {"affine"}
    img = tmp_path / "img"
    assert repro.main(["--root", str(tmp_path / "studies"), "--out", str(img), "--claims", "7"]) == 0
    out = capsys.readouterr().out
    assert "lateral-compression-medium strain 0.1 − strain 0, mean_tau_eq_Pa (Welch 95%): -0.1 T: " in out
    assert "lateral-compression-medium strain 0.2 − strain 0, mean_alignment (Welch 95%): -0.1 T: " in out
    assert "lateral-compression-medium strain 0.2 − strain 0, mean_alignment: " in out and " of 30 frames after t₀" in out
    assert "+3 T: " in out and "n/a (n = 0)" not in out
    assert [f.name for f in img.iterdir()] == ["repro_claim7_compression_medium.png"]
