"""HDF5 output (h5py). Layout (docs/output.md):

    /                      attrs: format = "warpfilm-run", format_version, software_version,
                           scene (TOML text as run), parameters (JSON), effects (JSON), units (JSON)
    /frames/000000 ...     one group per frame, attrs: time [s], step, count
        position  (n,3) f8 [um]     director (n,3) f8      length (n,) f8 [um]
        radius    (n,)  f8 [um]     velocity (n,3) f8 [um/s]  angular_velocity (n,3) f8 [1/s]
        growth_rate (n,) f8 [1/s]   id (n,) i4             parent_id (n,) i4 (-1 = seed)
        gel/position (m,3) f4 [um]  (gel scenes only)

The file is flushed after every frame, so a killed run keeps every completed frame.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import __version__

FORMAT = "warpfilm-run"
FORMAT_VERSION = 1
_UNITS = {"position": "um", "director": "1", "length": "um", "radius": "um", "velocity": "um/s",
          "angular_velocity": "1/s", "growth_rate": "1/s", "id": "1", "parent_id": "1"}


class RunWriter:
    def __init__(self, path, model, scene_text: str = "", overwrite: bool = False):
        path = Path(path)
        if path.exists() and not overwrite:
            raise FileExistsError(f"{path} exists: choose another --out or pass --overwrite")
        import h5py

        self.path = path
        self.model = model
        self.f = h5py.File(path, "w")
        a = self.f.attrs
        a["format"] = FORMAT
        a["format_version"] = FORMAT_VERSION
        a["software_version"] = __version__
        a["scene"] = scene_text
        a["parameters"] = json.dumps(model.params.to_dict())
        a["effects"] = json.dumps(sorted(model.effects))
        a["units"] = json.dumps({"length": "um", "time": "s", "force": "pN", "stress": "Pa"})
        a["time_step"] = model.dt
        a["stability"] = model.stability.summary()
        self.frames = self.f.create_group("frames")
        self.f.flush()
        self.nframes = 0

    def write_frame(self, sim):
        st = sim.state
        d = st.to_numpy()
        d["radius"] = np.full(d["length"].shape, sim.model.params.cell.radius)
        g = self.frames.create_group(f"{self.nframes:06d}")
        g.attrs["time"] = st.time
        g.attrs["step"] = st.steps
        g.attrs["count"] = d["length"].shape[0]
        for k, v in d.items():
            ds = g.create_dataset(k, data=v)
            ds.attrs["unit"] = _UNITS[k]
        if getattr(sim, "gel", None) is not None:
            gg = g.create_group("gel")
            ds = gg.create_dataset("position", data=sim.gel.x.numpy().astype(np.float32))
            ds.attrs["unit"] = "um"
        self.nframes += 1
        self.f.flush()

    def close(self):
        if self.f:
            self.f.close()
            self.f = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class Frame:
    def __init__(self, group):
        self._g = group
        self.time = float(group.attrs["time"])
        self.step = int(group.attrs["step"])

    @property
    def cells(self) -> dict:
        return {k: self._g[k][()] for k in self._g.keys() if k != "gel"}

    @property
    def gel(self) -> dict | None:
        """Gel particles of this frame (``position`` (m, 3) float32 [µm]), or None."""
        if "gel" not in self._g:
            return None
        return {k: self._g["gel"][k][()] for k in self._g["gel"].keys()}


class Run:
    """A run file opened for reading: ``.frames`` (a sequence of ``Frame``), ``.scene``."""

    def __init__(self, path):
        import h5py

        self.f = h5py.File(path, "r")
        if self.f.attrs.get("format") != FORMAT:
            raise ValueError(f"{path} is not a warpfilm run file")
        self._names = sorted(self.f["frames"].keys())

    @property
    def frames(self):
        return [Frame(self.f["frames"][k]) for k in self._names]

    @property
    def scene(self) -> str:
        return str(self.f.attrs["scene"])

    @property
    def parameters(self) -> dict:
        return json.loads(self.f.attrs["parameters"])

    def close(self):
        self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_run(path) -> Run:
    return Run(path)
