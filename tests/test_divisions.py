"""warpfilm.divisions on constructed frames with known answers: a pair that stays collinear is
stable, a pair whose daughter turns at a known rate is unstable at the known time, with θ, |ω|,
lengths and τ_eq traced; a pair the run does not follow for the window is open."""
import math

import numpy as np
import pytest

from warpfilm.analysis import as_frame
from warpfilm.divisions import Divisions


def _frame(t, cells):
    """cells: list of (id, parent, director, length, omega_z [rad/s], stress scale [Pa])."""
    n = len(cells)
    d = np.array([c[2] for c in cells], dtype=float)
    stress = np.zeros((n, 3, 3))
    for k, c in enumerate(cells):
        stress[k] = np.diag([c[5], -c[5], 0.0])  # pure shear: tau_eq = sqrt(3) * scale
    return as_frame({"id": np.array([c[0] for c in cells]), "parent_id": np.array([c[1] for c in cells]),
                     "director": d, "length": np.array([c[3] for c in cells], dtype=float),
                     "position": np.zeros((n, 3)), "angular_velocity": np.array([[0.0, 0.0, c[4]] for c in cells]),
                     "stress": stress}, time=t)


def _dir(deg):
    a = math.radians(deg)
    return (math.cos(a), math.sin(a), 0.0)


def _run(rate_deg_min=3.0, frames=9, dt=300.0):
    """Mother 0 (t = 0) divides into 1, 2 (collinear, stays so) and mother 3 into 4, 5 where 5
    turns about z at rate_deg_min; frames every dt seconds."""
    out = [_frame(0.0, [(0, -1, _dir(0), 4.0, 0.0, 1.0), (3, -1, _dir(0), 4.0, 0.0, 1.0)])]
    w = math.radians(rate_deg_min) / 60.0
    for k in range(1, frames):
        t = k * dt
        turn = rate_deg_min * (t - dt) / 60.0
        out.append(_frame(t, [(1, 0, _dir(0), 2.0 + 0.001 * t, 0.0, 2.0), (2, 0, _dir(180), 2.0 + 0.001 * t, 0.0, 2.0),
                              (4, 3, _dir(0), 2.0, 0.0, 3.0), (5, 3, _dir(turn), 2.0, w, 3.0)]))
    return out


def test_a_collinear_pair_is_stable_and_a_turning_one_unstable_at_the_known_time():
    dv = Divisions(window_s=1800.0, unstable_deg=30.0).compute(_run())
    ev = {e.daughters: e for e in dv.events}
    assert set(ev) == {(1, 2), (4, 5)}
    a, b = ev[(1, 2)], ev[(4, 5)]
    assert a.parent == 0 and b.parent == 3 and a.time == 300.0
    assert a.state == "stable" and np.allclose(a.theta_deg, 0.0, atol=1e-6)  # anti-parallel axes are collinear
    assert b.state == "unstable"
    np.testing.assert_allclose(b.t, np.arange(len(b.t)) * 300.0)
    np.testing.assert_allclose(b.theta_deg, 3.0 * b.t / 60.0, atol=1e-6)  # 3 deg/min from the first frame
    np.testing.assert_allclose(b.omega_deg_min[:, 1], 3.0)
    np.testing.assert_allclose(b.omega_deg_min[:, 0], 0.0)
    np.testing.assert_allclose(b.tau_eq, 3.0 * math.sqrt(3.0))
    np.testing.assert_allclose(a.length[:, 0], 2.0 + 0.001 * (a.t + 300.0))
    assert b.max_theta_deg >= 30.0 and a.max_theta_deg < 1e-6
    assert dv.counts() == {"unstable": 1, "stable": 1, "open": 0} and dv.unstable_fraction() == 0.5


def test_the_threshold_and_the_window_decide():
    # at 3 deg/min a 30 deg turn takes 10 min: a 5 min window sees 15 deg (stable), a 40 deg threshold is not reached
    assert {e.daughters: e.state for e in Divisions(window_s=300.0).compute(_run()).events}[(4, 5)] == "stable"
    assert {e.daughters: e.state for e in Divisions(window_s=1800.0, unstable_deg=40.0).compute(_run()).events}[(4, 5)] \
        == "unstable"  # 30 min at 3 deg/min: 90 deg > 40
    slow = Divisions(window_s=1800.0, unstable_deg=40.0).compute(_run(rate_deg_min=0.5))
    assert {e.daughters: e.state for e in slow.events}[(4, 5)] == "stable"  # 0.5 deg/min * 30 min = 15 deg < 40


def test_a_pair_past_the_end_of_the_run_is_open_and_a_daughter_that_divides_ends_its_pair():
    short = Divisions(window_s=1800.0).compute(_run(rate_deg_min=0.1, frames=4))  # 15 min followed of 30
    assert {e.daughters: e.state for e in short.events} == {(1, 2): "open", (4, 5): "open"}
    assert math.isnan(short.unstable_fraction())
    run = _run(rate_deg_min=0.1)
    # daughter 1 divides at the fourth frame into 6, 7: pair (1, 2) ends there (decided stable), (6, 7) starts
    for k in range(4, len(run)):
        c = run[k].cells
        keep = c["id"] != 1
        cells = {key: v[keep] for key, v in c.items()}
        extra = _frame(run[k].time, [(6, 1, _dir(0), 1.0, 0.0, 1.0), (7, 1, _dir(0), 1.0, 0.0, 1.0)]).cells
        run[k] = as_frame({key: np.concatenate([cells[key], extra[key]]) for key in cells}, time=run[k].time)
    ev = {e.daughters: e for e in Divisions(window_s=1800.0).compute(run).events}
    assert set(ev) == {(1, 2), (4, 5), (6, 7)}
    assert ev[(1, 2)].state == "stable" and len(ev[(1, 2)].t) == 3
    assert ev[(6, 7)].state == "open"


def test_bad_settings_and_frames_without_ids_are_named():
    with pytest.raises(ValueError, match="window_s"):
        Divisions(window_s=0.0)
    with pytest.raises(ValueError, match="unstable_deg"):
        Divisions(unstable_deg=120.0)
    with pytest.raises(KeyError, match="cell ids"):
        Divisions().compute([as_frame({"position": np.zeros((1, 3)), "director": np.array([[1.0, 0, 0]])})] * 2)


def test_frames_on_whole_steps_just_past_the_window_end_count_as_at_it():
    # 300 s frames at dt = 1.8 s land every 300.6 s: the fifth frame (1202.4 s after the first) closes a 1200 s window
    ev = {e.daughters: e for e in Divisions(window_s=1200.0).compute(_run(rate_deg_min=0.1, frames=6, dt=300.6)).events}
    assert ev[(1, 2)].state == "stable" and len(ev[(1, 2)].t) == 5
    assert {e.daughters: e.state for e in Divisions(window_s=1200.0).compute(_run(rate_deg_min=0.1, frames=5, dt=300.6)).events} \
        == {(1, 2): "open", (4, 5): "open"}
