"""analyze flags results computed from too few cells (issue 18): a 2-cell colony gives a
contact angle and an S, but never without a warning."""
import subprocess
import sys

import numpy as np

import warpfilm as wf
from warpfilm.analysis import MIN_CELLS, TimeSeries
from warpfilm.runner import start
from warpfilm.scene import load_scene


def test_two_cells_are_flagged(tmp_path):
    out = tmp_path / "two.h5"
    start(load_scene("colony", ["run.stop_count=2"]), out, device="cpu", progress=False)
    with wf.open_run(out) as run:
        ts = TimeSeries().compute(run)
        assert np.all(ts.small_n == (ts.data["count"] < min(MIN_CELLS.values()))) and ts.small_n.all()
    r = subprocess.run([sys.executable, "-m", "warpfilm", "analyze", str(out), "-o", str(tmp_path / "a")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    warn = [ln for ln in r.stderr.splitlines() if ln.startswith("warpfilm: warning:")]
    assert len(warn) == 1 and "fewer than 20 cells" in warn[0] and "contact angle" in warn[0], r.stderr
    rows = (tmp_path / "a" / "timeseries.csv").read_text().splitlines()
    head = rows[0].split(",")
    assert head[-1] == "small_n"
    assert all(ln.split(",")[-1] == "1" for ln in rows[1:])


def test_a_large_enough_colony_is_not_flagged(tmp_path):
    out = tmp_path / "c.h5"
    start(load_scene("colony", ["run.stop_count=24", "run.frame_interval=36000.0"]), out, device="cpu",
          progress=False)
    with wf.open_run(out) as run:
        ts = TimeSeries().compute(run)
    assert list(ts.small_n) == [True, False]  # the seed frame is flagged, the last (>= 20 cells) is not
