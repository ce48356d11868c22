"""Batched worlds (warpfilm.worlds): world by world bit for bit the frames of separate runs, per-world
stop conditions, no force across worlds, resume of a batch, and the errors of an incompatible batch."""
from __future__ import annotations

import copy

import h5py
import numpy as np
import pytest

from warpfilm.model import Model
from warpfilm.params import ParameterError
from warpfilm.runner import resume, start
from warpfilm.scene import load_scene, scene_from_dict
from warpfilm.simulation import Simulation
from warpfilm.worlds import check_batch

FRAME_SETS = ("cells", "frames")


def _scene(**sets):
    """The colony with a small box, frames every 1800 s, and ``sets`` as {"section.field": v}."""
    base = load_scene("colony")
    data = copy.deepcopy(base.data)
    data["box"] = {"lo": [-20.0, -20.0, 0.0], "hi": [20.0, 20.0, 12.0]}
    data["run"] = {"duration": 4 * 3600.0, "frame_interval": 1800.0, "stop_count": 12}
    for k, v in sets.items():
        sec, name = k.split(".")
        data.setdefault(sec, {})[name] = v
    return scene_from_dict(data, "")


WORLDS = [
    {"dynamics.seed": 11},
    {"dynamics.seed": 12, "cell.shell_modulus": 450.0, "substrate.adhesion": 120.0},
    {"dynamics.seed": 13, "substrate.friction": 1e5, "run.stop_count": 6},  # stops early, at its own count
    {"dynamics.seed": 14, "cell.shell_modulus": 250.0, "run.duration": 5400.0},  # stops early, at its own time
]


def _frames(path):
    out = {}
    with h5py.File(path, "r") as f:
        for g in FRAME_SETS:
            for name, ds in f[g].items():
                out[f"{g}/{name}"] = ds[()]
    return out


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].shape == b[k].shape, k
        assert np.array_equal(a[k], b[k], equal_nan=True), k


@pytest.fixture(scope="module")
def separate(tmp_path_factory):
    d = tmp_path_factory.mktemp("separate")
    paths = []
    for k, sets in enumerate(WORLDS):
        p = d / f"w{k}.h5"
        start(_scene(**sets), p, device="cpu", progress=False)
        paths.append(p)
    return paths


def test_batch_frames_equal_separate_runs_bit_for_bit(separate, tmp_path):
    outs = [tmp_path / f"b{k}.h5" for k in range(len(WORLDS))]
    stats = start([_scene(**s) for s in WORLDS], outs, device="cpu", progress=False)
    for k, (a, b) in enumerate(zip(separate, outs)):
        _same(_frames(a), _frames(b))
    # the early stops happened where they should: world 2 at its stop_count, world 3 at its duration
    assert stats[2]["stopped"] and stats[2]["cells"] >= 6
    assert not stats[3]["stopped"] and stats[3]["steps"] == int(np.ceil(5400.0 / Model(_scene().params).dt - 1e-9))
    with h5py.File(outs[3], "r") as f:
        assert f["frames/time"][-1] == pytest.approx(5400.0, abs=1.0)


def test_world_fields_are_the_only_ones_that_may_differ():
    with pytest.raises(ParameterError, match="cell.radius"):
        check = [_scene(), _scene(**{"cell.radius": 0.7})]
        Model(check[0].params, check[0].effects, check[0].box, worlds=[s.params for s in check])
    with pytest.raises(ParameterError, match="frame_interval"):
        check_batch([_scene(), _scene(**{"run.frame_interval": 900.0})])
    with pytest.raises(ParameterError, match="scheme"):
        a, b = _scene(**{"numerics.scheme": "global"}), _scene(**{"numerics.scheme": "global", "dynamics.seed": 3})
        Model(a.params, a.effects, a.box, worlds=[a.params, b.params])


def test_no_force_crosses_worlds():
    """Two worlds whose cells occupy the very same places: each world's forces are those of
    its cells alone (a contact across worlds would double them, and add the other's)."""
    sc = _scene()
    pos = np.array([[0.0, 0.0, 0.7], [1.2, 0.3, 0.7], [0.5, 1.1, 0.7]])
    dirs = np.array([[1.0, 0.0, 0.0], [0.8, 0.6, 0.0], [0.0, 1.0, 0.0]])
    p1 = sc.params.replace(cell=sc.params.cell.replace(shell_modulus=600.0))

    def forces(params_list, per_world):
        m = Model(params_list[0], sc.effects, sc.box, device="cpu", worlds=params_list)
        s = Simulation(m, capacity=8)
        for w, (x, d) in enumerate(per_world):
            s.add_cells(x, d, 2.0, world=w)
        s.solver.eval_forces(s.state)
        return s.solver.acc.f.numpy(), s.solver.acc.m.numpy(), s.state.capacity

    f1, m1, _ = forces([sc.params], [(pos, dirs)])
    f2, m2, _ = forces([p1], [(pos[:2], dirs[:2])])
    fb, mb, cap = forces([sc.params, p1], [(pos, dirs), (pos[:2], dirs[:2])])
    assert np.array_equal(fb[:3], f1[:3]) and np.array_equal(mb[:3], m1[:3])
    assert np.array_equal(fb[cap:cap + 2], f2[:2]) and np.array_equal(mb[cap:cap + 2], m2[:2])
    assert np.abs(f1[:3]).max() > 0 and np.abs(f2[:2]).max() > 0
    assert not np.array_equal(f2[:2], f1[:2])  # the worlds differ (E0 and the third cell)


def test_resume_of_a_batch_is_bit_identical(separate, tmp_path):
    outs = [tmp_path / f"r{k}.h5" for k in range(len(WORLDS))]
    scenes = [_scene(**s) for s in WORLDS]
    first = start(scenes, outs, device="cpu", wall_limit=0.0, progress=False)  # stops at its first host check
    assert all(s["wall_limited"] for s in first)
    res = resume(outs, device="cpu", progress=False)
    assert sum(r is not None for r in res) == len(WORLDS)
    for a, b in zip(separate, outs):
        _same(_frames(a), _frames(b))
    assert resume(outs, device="cpu", progress=False) == [None] * len(WORLDS)  # all finished: nothing to do


def test_a_world_file_resumes_alone(separate, tmp_path):
    """A batch's world file is an ordinary run file: ``warpfilm resume`` continues it as a single
    run, and its frames are those of the uninterrupted run alone."""

    outs = [tmp_path / f"s{k}.h5" for k in range(2)]
    start([_scene(**s) for s in WORLDS[:2]], outs, device="cpu", wall_limit=0.0, progress=False)
    for k, o in enumerate(outs):
        resume(o, device="cpu", progress=False)
        _same(_frames(separate[k]), _frames(o))
