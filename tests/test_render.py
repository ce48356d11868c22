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
    ov = ["box.lo=[-8.0, -8.0, 0.0]", "box.hi=[8.0, 8.0, 6.0]", "run.frame_interval=1800.0", "run.stop_count=4"]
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
    assert len(files) == 2 * n + 1
    import pyvista as pv

    last = pv.read(tmp_path / "vtk" / f"cells_{n - 1:06d}.vtp")
    assert "director" in last.point_data and last.n_points > 0
    pvd = (tmp_path / "vtk" / "run.pvd").read_text()
    assert pvd.count("<DataSet") == 2 * n and f'timestep="{run_times[-1]:.6g}"' in pvd
