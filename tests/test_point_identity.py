"""A point's id survives the model growing a field: a parameter added with a default that keeps
the behaviour from before it (``_p(added=...)``) is left out of the resolved scene that names a
point while it holds that default, so finished runs are not run again — above all the paper-size
GPU runs of the reproduction, whose records travel as ``benchmarks/results/repro/paper_skeleton.tgz``.
Set to anything else, the field makes a new point. CPU, seconds (no simulation)."""
import dataclasses
import json
import tarfile
from pathlib import Path

import pytest

from warpfilm.params import SECTIONS, Parameters, identity_parameters
from warpfilm.study import load_study
from warpfilm.study.spec import content_id, point_id, resolved_scene

SKELETON = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "repro" / "paper_skeleton.tgz"


def _added_fields():
    p = Parameters()
    return [(k, f) for k in SECTIONS for f in dataclasses.fields(getattr(p, k)) if f.metadata.get("added")]


def test_added_fields_at_their_default_leave_the_id_alone_and_set_make_a_new_point():
    added = _added_fields()
    assert {(k, f.name) for k, f in added} >= {("gel", "fine_shape"), ("gel", "near_factor"), ("gel", "sweeps")}
    full = Parameters().to_dict()
    ident = identity_parameters(full)
    for k, f in added:
        assert f.name in full[k] and f.name not in ident[k]
    # a field at its default, written in the scene or not: the same point
    data = _scene("g2")
    same = json.loads(json.dumps(data))
    same.setdefault("gel", {})["sweeps"] = 1
    same["gel"]["near_factor"] = 0.0
    assert point_id(data) == point_id(same)
    other = json.loads(json.dumps(data))
    other.setdefault("gel", {})["near_factor"] = 1.5
    other["gel"]["step_every"] = 5
    assert point_id(other) != point_id(data)
    assert resolved_scene(other)["parameters"]["gel"]["near_factor"] == 1.5
    # g2 declares the lens (not the default), so its id holds it; the ball, its default, is left out
    assert resolved_scene(data)["parameters"]["gel"]["fine_shape"] == "lens"
    ball = json.loads(json.dumps(data))
    ball["gel"]["fine_shape"] = "ball"
    assert "fine_shape" not in resolved_scene(ball)["parameters"]["gel"] and point_id(ball) != point_id(data)


def _scene(name):
    import tomllib

    from warpfilm.scene import builtin_scenes

    return tomllib.loads(Path(builtin_scenes()[name]).read_text())


def test_the_reproductions_finished_gpu_runs_are_still_the_studies_points():
    """Each done point of the carried skeleton is a point of today's study under the same id: a field
    added without ``added=`` (or a default changed) would make the GPU runs of 2026-12-25 run again —
    if a default changed the physics on purpose, the skeleton has to be rebuilt and the runs redone."""
    if not SKELETON.is_file():
        pytest.skip("no skeleton in this checkout")
    done = {}
    with tarfile.open(SKELETON) as tf:
        for m in tf.getmembers():
            parts = Path(m.name).parts
            if len(parts) >= 3 and parts[-1] == "status.json" and parts[-3] == "points":
                st = json.load(tf.extractfile(m))
                if st.get("state") == "done":
                    done[parts[-2]] = st
        studies = {Path(m.name).parts[-2] for m in tf.getmembers() if m.name.endswith("/study.toml")}
    assert len(done) >= 21 and studies
    ids = {p.id for s in studies for p in load_study(s).points}
    missing = sorted(set(done) - ids)
    assert not missing, (f"{len(missing)} of the {len(done)} finished paper-size runs no longer match a point of "
                         f"{sorted(studies)}: {missing[:5]}")
    assert content_id(resolved_scene(_scene("g2"))) == point_id(_scene("g2"))
