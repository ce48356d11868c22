"""This machine's calibrated stepping rates (warpfilm.calibration): the cache is keyed by host,
CPU, device and commit (another key finds nothing), estimates say whose rates they use, and a
run's summary prints the estimate beside the time it took (issue 39)."""
import io
import json

import pytest

from warpfilm import calibration, measure
from warpfilm.runner import estimate_wall, start
from warpfilm.scene import load_scene


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("WARPFILM_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _fake(t_step=2e-4, t_cell=0.0, g_step=1e-3, t_particle=1e-6, scale=2.0):
    return {"identity": calibration.identity("cpu"), "measured": "2026-12-25 00:00:00",
            "cells": {"t_step": t_step, "t_cell": t_cell}, "gel": {"t_step": g_step, "t_particle": t_particle,
                                                                  "build_scale": scale}}


def test_the_cache_is_keyed_by_machine_device_and_commit(cache, monkeypatch):
    assert calibration.load("cpu") is None
    r = _fake()
    p = calibration.save(r)
    assert p.parent == cache and calibration.load("cpu") == r
    ident = calibration.identity("cpu")
    assert set(ident) == {"host", "cpu", "device", "warpfilm", "commit"} and ident["device"] == "cpu"
    # another commit, another host or another CPU: another key, nothing cached there
    monkeypatch.setattr(calibration, "_commit", lambda: "0123456789ab")
    assert calibration.load("cpu") is None
    monkeypatch.undo()
    monkeypatch.setenv("WARPFILM_CACHE_DIR", str(cache))
    assert calibration.load("cpu") == r
    monkeypatch.setattr(calibration.socket, "gethostname", lambda: "another-host")
    assert calibration.load("cpu") is None
    monkeypatch.undo()
    monkeypatch.setenv("WARPFILM_CACHE_DIR", str(cache))
    monkeypatch.setattr(calibration, "_cpu_model", lambda: "Another CPU")
    assert calibration.load("cpu") is None
    monkeypatch.undo()
    monkeypatch.setenv("WARPFILM_CACHE_DIR", str(cache))
    # a file under this key whose identity is not this machine's (copied from elsewhere) is not used
    d = json.loads(p.read_text())
    d["identity"]["host"] = "elsewhere"
    p.write_text(json.dumps(d))
    assert calibration.load("cpu") is None


def test_estimates_are_labelled_with_the_machine_whose_rates_they_use(cache):
    sc = load_scene("colony")
    ref = estimate_wall(sc)
    assert ref["cpu"]["source"] == "reference" and "not this machine" in ref["cpu"]["what"]
    assert "--calibrate" in ref["cpu"]["what"]
    calibration.save(_fake(t_step=2e-4, t_cell=0.0))
    here = estimate_wall(sc)
    ident = calibration.identity("cpu")
    assert here["cpu"]["source"] == "this machine" and ident["host"] in here["cpu"]["what"]
    assert ident["cpu"] in here["cpu"]["what"] and ident["commit"] in here["cpu"]["what"]
    assert here["cpu"]["step_s"] == pytest.approx(2e-4) and here["cpu"]["total_s"] == pytest.approx(2e-4 * here["steps"])
    assert here["cuda"]["source"] == "reference"  # no GPU calibration here
    # a gel scene: the gel's per-step overhead + per particle cost, and the build scaled
    g = load_scene("g2-small")
    a, b = estimate_wall(g, rates={"cpu": None}), estimate_wall(g)
    assert b["cpu"]["step_s"] == pytest.approx(1e-3 + 1e-6 * b["particles"])
    assert b["cpu"]["build_s"] == pytest.approx(2.0 * a["cpu"]["build_s"])


def test_a_run_prints_its_estimate_beside_the_time_it_took(cache, tmp_path):
    out = io.StringIO()
    start(load_scene("colony", ["run.stop_count=4"]), tmp_path / "a.h5", device="cpu", progress=False, stream=out)
    line = [x for x in out.getvalue().splitlines() if "wall time: estimated" in x]
    assert len(line) == 1 and "another machine's rates" in line[0] and "took" in line[0], out.getvalue()
    calibration.save(_fake())
    out = io.StringIO()
    start(load_scene("colony", ["run.stop_count=4"]), tmp_path / "b.h5", device="cpu", progress=False, stream=out)
    (line,) = [x for x in out.getvalue().splitlines() if "wall time: estimated" in x]
    assert "this machine's rates" in line and calibration.identity("cpu")["host"] in line


def test_calibrate_measures_and_caches(cache, monkeypatch):
    """A shortened calibration (fewer steps, smaller gels) writes this machine's entry."""
    monkeypatch.setattr(calibration, "CELL_STEPS", 100)
    monkeypatch.setattr(calibration, "GEL_STEPS", 10)
    monkeypatch.setattr(calibration, "GEL_HALF_WIDTHS", (7.0, 9.0))
    r = measure.calibrate("cpu", stream=io.StringIO())
    assert calibration.load("cpu") == json.loads(json.dumps(r))
    assert r["cells"]["t_step"] + r["cells"]["t_cell"] > 0 and r["gel"]["t_particle"] + r["gel"]["t_step"] > 0
    assert r["gel"]["build_scale"] > 0 and [s[0] for s in r["cells"]["samples"]] == [1, 64]
