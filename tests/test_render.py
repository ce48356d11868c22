"""Pictures and VTK files from run files (pyvista, off-screen)."""
import subprocess
import sys

import numpy as np
import pytest

import warpfilm as wf
from warpfilm.render import capsule_mesh, cell_field, export_vtk, local_order
from warpfilm.runner import start
from warpfilm.scene import load_scene


@pytest.fixture(scope="module")
def gel_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("r") / "g.h5"
    eff = 'effects=["cell_contact", "growth", "substrate", "noise", "gel", "gel_substrate", "cell_gel", "stress"]'
    ov = ["box.lo=[-8.0, -8.0, 0.0]", "box.hi=[8.0, 8.0, 6.0]", "run.frame_interval=1800.0", "run.stop_count=4",
          "run.gel_every=3", eff]
    start(load_scene("g2-small", ov), out, device="cpu", duration=7200.0, progress=False)
    return out


def test_capsules_have_the_cells_extent():
    x = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 1.0]])
    d = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    pts, faces, owner = capsule_mesh(x, d, np.array([2.0, 3.0]), np.array([0.8, 0.8]))
    a, b = pts[owner == 0], pts[owner == 1]
    np.testing.assert_allclose([a[:, 0].min(), a[:, 0].max()], [-1.8, 1.8], atol=1e-6)
    np.testing.assert_allclose([b[:, 2].min(), b[:, 2].max()], [1.0 - 2.3, 1.0 + 2.3], atol=1e-6)
    assert faces.shape[1] == 4 and faces[:, 1:].max() == pts.shape[0] - 1


def test_local_order_and_fields():
    rng = np.random.default_rng(1)
    x = rng.random((300, 3)) * 4
    d = np.tile([0.0, 1.0, 0.0], (300, 1))
    np.testing.assert_allclose(local_order(x, d), 1.0, atol=1e-9)
    d = rng.normal(size=(3000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    assert local_order(rng.random((3000, 3)) * 2, d).mean() < 0.1
    with pytest.raises(wf.ParameterError, match="--color 'pressure' is not a field"):
        cell_field({"director": d, "length": np.ones(3000)}, "pressure")


def test_render_png_movie_and_vtk(gel_run, tmp_path):
    r = subprocess.run([sys.executable, "-m", "warpfilm", "render", str(gel_run), "-o", str(tmp_path / "p.png"),
                        "--color", "height"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    png = (tmp_path / "p.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    from PIL import Image

    im = np.asarray(Image.open(tmp_path / "p.png").convert("RGB"))
    assert im.shape[2] == 3 and len(np.unique(im.reshape(-1, 3), axis=0)) > 50  # not a blank picture
    r = subprocess.run([sys.executable, "-m", "warpfilm", "render", str(gel_run), "--movie", "-o",
                        str(tmp_path / "m.gif")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert Image.open(tmp_path / "m.gif").n_frames == 5
    r = subprocess.run([sys.executable, "-m", "warpfilm", "render", str(gel_run), "--frame", "9"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "--frame 9 is out of range" in r.stderr
    with wf.open_run(gel_run) as run:
        files = export_vtk(run, tmp_path / "vtk")
        n = len(run.frames)
        run_times = run.times
    assert len(files) == n + (n + 1) // 2 + 3  # cells every frame, gel every 2nd, run/cells/gel.pvd
    import pyvista as pv

    last = pv.read(tmp_path / "vtk" / f"cells_{n - 1:06d}.vtp")
    assert "director" in last.point_data and last.n_points > 0
    pvd = (tmp_path / "vtk" / "run.pvd").read_text()
    assert pvd.count("<DataSet") == 2 * n and f'timestep="{round(run_times[-1], 3):.10g}"' in pvd


# --- issue 18: VTK arrays, the .pvd time series, movies, glass, scale bar, generations ----------------

def test_vtk_gel_arrays_and_a_pvd_with_every_step(gel_run, tmp_path):
    """The .pvd, read the way ParaView reads it (vtkPVDReader through pyvista), has every frame
    time, and each step has both parts (cells, gel) with the gel's arrays, also at frames without
    stored gel positions (gel_every = 3); the run's last frame (its stop_count, frame 4) carries
    the gel although 4 is not a multiple of 3."""
    import pyvista as pv

    with wf.open_run(gel_run) as run:
        export_vtk(run, tmp_path / "vtk")
        times = run.times
        stored = [f.gel is not None for f in run.frames]
        ref = run.gel_reference()
    assert stored == [True, False, False, True, True]
    reader = pv.get_reader(str(tmp_path / "vtk" / "run.pvd"))
    np.testing.assert_allclose(reader.time_values, np.round(times, 3), rtol=0, atol=1e-6)
    disp = []
    for t in reader.time_values:
        reader.set_active_time_value(t)
        blocks = reader.read()
        assert blocks.n_blocks == 2
        cells, gel = blocks[0], blocks[1]
        assert cells.n_points > 0 and {"director", "generation", "stress"} <= set(cells.point_data.keys())
        assert {"displacement", "|displacement|", "modulus_factor", "stress", "pressure"} <= set(gel.point_data.keys())
        assert gel.point_data["displacement"].shape == (gel.n_points, 3) and gel.point_data["stress"].shape[1] == 6
        np.testing.assert_allclose(gel.point_data["modulus_factor"], ref["ymod"])
        disp.append(float(np.abs(gel.point_data["|displacement|"]).max()))
    assert disp[0] == 0.0 and disp[-1] > 0.0  # displacement from the network as built
    for name in ("cells.pvd", "gel.pvd"):
        r = pv.get_reader(str(tmp_path / "vtk" / name))
        assert len(r.time_values) == len(times)


class _Recorder:
    """Wraps a pyvista Plotter and records camera and colour ranges at every screenshot."""

    def __init__(self, size):
        import pyvista as pv

        self.p = pv.Plotter(off_screen=True, window_size=list(size))
        self.shots = []

    def __getattr__(self, name):
        return getattr(self.p, name)

    def __setattr__(self, name, value):
        if name in ("p", "shots"):
            object.__setattr__(self, name, value)
        else:
            setattr(self.p, name, value)

    def screenshot(self, path):
        ranges = sorted(tuple(np.round(a.mapper.scalar_range, 9)) for a in self.p.actors.values()
                        if getattr(getattr(a, "mapper", None), "scalar_visibility", False))
        self.shots.append((tuple(map(tuple, self.p.camera_position)), ranges))
        return self.p.screenshot(path)


def test_movie_keeps_one_camera_and_one_colour_range(gel_run, tmp_path):
    from warpfilm.render import render_movie

    rec = _Recorder((320, 240))
    with wf.open_run(gel_run) as run:
        render_movie(run, tmp_path / "m.gif", color="height", plotter=rec)
        heights = np.concatenate([f.cells["position"][:, 2] for f in run.frames])
        n = len(run.frames)
    rec.p.close()
    shots = rec.shots[1:]  # the first fixes the camera on the last frame
    assert len(shots) == n
    assert len({cam for cam, _ in shots}) == 1
    assert len({tuple(r) for _, r in shots}) == 1
    ranges = shots[0][1]
    assert any(abs(lo - heights.min()) < 1e-6 and abs(hi - heights.max()) < 1e-6 for lo, hi in ranges), ranges


@pytest.fixture(scope="module")
def colony_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("c") / "c.h5"
    start(load_scene("colony", ["run.stop_count=16", "run.frame_interval=600.0"]), out, device="cpu", progress=False)
    return out


def test_pictures_show_the_glass_and_a_scale_bar(colony_run, tmp_path):
    from PIL import Image

    from warpfilm.render import GLASS_RGB, _scene_meshes, nice_length, render_frame

    assert [nice_length(s) for s in (4.0, 10.0, 30.0, 200.0)] == [1.0, 2.0, 5.0, 50.0]
    with wf.open_run(colony_run) as run:
        fr = run.frames[-1]
        kinds = {k: (m, lab) for k, m, lab in _scene_meshes(run, fr, "height", True)}
        assert {"cells", "glass", "scale bar"} <= set(kinds)
        glass = kinds["glass"][0]
        assert np.allclose(glass.points[:, 2], 0.0)
        lo, hi = fr.cells["position"].min(0), fr.cells["position"].max(0)
        assert glass.bounds[0] < lo[0] and glass.bounds[1] > hi[0]
        b, label = kinds["scale bar"][0].bounds, kinds["scale bar"][1]
        bar = nice_length(max(hi[0] - lo[0], hi[1] - lo[1]))
        assert label == f"{bar:g} um" and np.isclose(b[1] - b[0], bar, rtol=1e-5)  # mesh bounds are float32
        render_frame(run, tmp_path / "c.png", color="height", size=(400, 300))
    im = np.asarray(Image.open(tmp_path / "c.png").convert("RGB")).reshape(-1, 3).astype(int)
    glass_px = np.all(np.abs(im - np.array(GLASS_RGB)) <= 3, axis=1).mean()
    black_px = np.all(im < 30, axis=1).mean()
    assert glass_px > 0.05 and black_px > 0.0005  # the glass plane, the bar and the texts


def test_generation_from_parent_ids():
    from warpfilm.render import lineage_generations

    # one seed (id 0); 0 -> 1, 2; 1 -> 3, 4; 4 -> 7, 8 with 4 never stored (found through its sister 3);
    # 2 -> 5, 6 and 5 -> 9, 10 with both 5 and 6 unstored: 9, 10 are lower bounds
    ids = [0, 1, 2, 3, 7, 8, 9, 10]
    parents = [-1, 0, 0, 1, 4, 4, 5, 5]
    gen, unknown = lineage_generations(ids, parents, seeds=1)
    assert [gen[i] for i in (0, 1, 2, 3, 7, 8)] == [0, 1, 1, 2, 3, 3]
    assert gen[9] == gen[10] == 2 and unknown == {5, 9, 10}


def test_color_generation_of_a_real_run(colony_run):
    """Frames every 600 s catch every mother; a binary tree from one seed has Σ 2^-g = 1."""
    from warpfilm.render import cell_field, run_generations

    with wf.open_run(colony_run) as run:
        c = run.frames[-1].cells
        g, lower = run_generations(run, c)
        v, label = cell_field(c, "generation", g)
    assert lower == 0 and label == "generation [1]"
    assert np.sum(2.0 ** -g) == pytest.approx(1.0) and g.max() >= 4
    assert np.array_equal(v, g)
    with pytest.raises(wf.ParameterError, match="lineage"):
        cell_field(c, "generation")
