"""Run files: HDF5 (h5py) in SWMR mode, crash-safe, with checkpoints. Layout in docs/output.md.

The file is created under a temporary name, every dataset is made (chunked, extendible), SWMR
(single-writer/multiple-reader) mode is switched on and only then is the file renamed to
its final name: from then on HDF5 keeps the file consistent on disk after every flush, so a
process killed at any moment (SIGKILL included) leaves a file that opens. Frames are appended
as rows; a frame counts only once ``/frames/committed`` says so, which is written last.
Checkpoints use two slots written alternately, each marked invalid while it is written, so
the previous checkpoint survives a kill during the next one.

Reading: ``open_run(path)`` (also while the run is still being written, or after a crash).
Resuming: ``resume(path)`` continues from the newest checkpoint; a file left open by a killed
writer cannot be reopened for writing by HDF5, so it is first copied (committed frames only)
into a fresh file that replaces it.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from . import __version__

FORMAT = "warpfilm-run"
FORMAT_VERSION = 2

#: per-cell frame fields: name → (dtype, trailing shape, unit)
CELL_FIELDS = {
    "position": ("f8", (3,), "um"), "director": ("f8", (3,), "1"), "length": ("f8", (), "um"),
    "radius": ("f8", (), "um"), "velocity": ("f8", (3,), "um/s"), "angular_velocity": ("f8", (3,), "1/s"),
    "growth_rate": ("f8", (), "1/s"), "id": ("i4", (), "1"), "parent_id": ("i4", (), "1"),
}
#: extra per-cell fields of scenes that declare the ``stress`` effect
STRESS_FIELDS = {"stress": ("f8", (3, 3), "Pa"), "stress_viscous": ("f8", (3, 3), "Pa")}


def cell_fields(model) -> dict:
    return {**CELL_FIELDS, **(STRESS_FIELDS if model.has("stress") else {})}


#: per-cell checkpoint arrays (State attribute → trailing shape); full capacity, model precision
_CK_CELLS = {"x": (3,), "n": (3,), "length": (), "u": (3,), "omega": (3,), "gamma": (), "cell_id": (), "parent_id": ()}
_CK_INTS = ("count", "next_id", "step", "overflow", "capped")
_CK_GEL = {"x": (3,), "v": (3,)}
_CK_GEL_ONE = ("anchor_disp", "anchor_strain")


def _h5():
    import h5py

    return h5py


def _extendible(g, name, dtype, trailing, rows=0, chunk_rows=4096, unit=None):
    ds = g.create_dataset(name, shape=(rows, *trailing), maxshape=(None, *trailing), dtype=dtype,
                          chunks=(max(1, chunk_rows), *trailing))
    if unit is not None:
        ds.attrs["unit"] = unit
    return ds


class RunWriter:
    """Writes frames and checkpoints of a ``Simulation`` into a run file.

    ``RunWriter(path, sim, scene=None, settings=None, overwrite=False)`` creates the file;
    ``RunWriter.append(path, sim)`` reopens one (after ``prepare_resume``). ``settings`` are
    the run's cadence (duration [s], frame_interval [s], stop_count, checkpoint_every frames)."""

    def __init__(self, path, sim, scene=None, settings: dict | None = None, overwrite: bool = False, _file=None):
        self.path = Path(path)
        self.sim = sim
        h5py = _h5()
        settings = dict(settings or {})
        self.checkpoint_every = int(settings.get("checkpoint_every", 1))
        self.gel_every = int(settings.get("gel_every", 1))
        if _file is not None:
            self.f = _file
            self.f.swmr_mode = True
            self.nframes = int(self.f["frames/committed"][0])
            return
        if self.path.exists() and not overwrite:
            raise FileExistsError(f"{self.path} exists: choose another --out or pass --overwrite")
        tmp = self.path.with_name(self.path.name + ".part")
        f = h5py.File(tmp, "w", libver="latest")
        model = sim.model
        a = f.attrs
        a["format"] = FORMAT
        a["format_version"] = FORMAT_VERSION
        a["software_version"] = __version__
        a["scene"] = scene.text if scene is not None else ""
        a["scene_data"] = json.dumps(scene.data if scene is not None else {})
        a["run_settings"] = json.dumps(settings)
        a["parameters"] = json.dumps(model.params.to_dict())
        a["effects"] = json.dumps(sorted(model.effects))
        a["units"] = json.dumps({"length": "um", "time": "s", "force": "pN", "stress": "Pa", "velocity": "um/s"})
        a["precision"] = model.precision
        a["device"] = str(model.device)
        a["time_step"] = model.dt
        a["stability"] = model.stability.summary()
        fr = f.create_group("frames")
        fr.create_dataset("committed", data=np.zeros(1, dtype=np.int64))
        for name, unit in (("time", "s"), ("step", "1"), ("count", "1"), ("offset", "1"), ("gel_index", "1")):
            _extendible(fr, name, "f8" if name == "time" else "i8", (), chunk_rows=256, unit=unit)
        cg = f.create_group("cells")
        for name, (dt, tr, unit) in cell_fields(model).items():
            _extendible(cg, name, dt, tr, unit=unit)
        gel = sim.gel
        if gel is not None:
            gg = f.create_group("gel")
            m = gel.count
            ds = gg.create_dataset("position", shape=(0, m, 3), maxshape=(None, m, 3), dtype="f4",
                                   chunks=(1, min(m, 1 << 16), 3))
            ds.attrs["unit"] = "um"
            if model.has("stress"):
                ds = gg.create_dataset("stress", shape=(0, m, 6), maxshape=(None, m, 6), dtype="f4",
                                       chunks=(1, min(m, 1 << 16), 6))
                ds.attrs["unit"] = "Pa"
                ds.attrs["components"] = "xx yy zz xy xz yz"
            net = gg.create_group("network")
            net.create_dataset("x_ref", data=gel.x_ref.numpy())
            net.create_dataset("anchor", data=gel.anchor.numpy())
            net.create_dataset("ymod", data=gel.ymod.numpy())
            # ELL rows stored packed (only the used slots, row by row): about half the padded size
            for count, names in (("bond_n", ("bond_j", "bond_l0")), ("ang_n", ("ang_ab", "ang_c0"))):
                n = getattr(gel, count).numpy()
                net.create_dataset(count, data=n)
                for name in names:
                    a = getattr(gel, name).numpy()
                    mask = np.arange(a.shape[1])[None, :] < n[:, None]
                    ds = net.create_dataset(name, data=a[mask], compression="gzip", compression_opts=1)
                    ds.attrs["slots"] = a.shape[1]
        ck = f.create_group("checkpoint")
        ck.create_dataset("step", data=np.full(2, -1, dtype=np.int64))
        ck.create_dataset("frame", data=np.full(2, -1, dtype=np.int64))
        st = sim.state
        real = model.np_real
        for s in (0, 1):
            g = ck.create_group(f"slot{s}")
            for name, tr in _CK_CELLS.items():
                dt = np.int32 if name in ("cell_id", "parent_id") else real
                _extendible(g, name, dt, tr, rows=st.capacity, chunk_rows=min(st.capacity, 1 << 16))
            g.create_dataset("ints", shape=(len(_CK_INTS) + 1,), dtype="i8")
            g.create_dataset("clock", shape=(1,), dtype="f8")
            if gel is not None:
                for name, tr in _CK_GEL.items():
                    g.create_dataset("gel_" + name, shape=(gel.count, *tr), dtype=real,
                                     chunks=(min(gel.count, 1 << 16), *tr))
                for name in _CK_GEL_ONE:
                    g.create_dataset("gel_" + name, shape=(1, 3), dtype=real)
        f.swmr_mode = True
        f.flush()
        os.replace(tmp, self.path)
        self.f = f
        self.nframes = 0

    @classmethod
    def append(cls, path, sim, settings: dict | None = None):
        """Reopen a (prepared) run file for more frames."""
        h5py = _h5()
        return cls(path, sim, settings=settings, _file=h5py.File(path, "r+", libver="latest"))

    # -- frames
    def write_frame(self, sim=None):
        """Append the live cells (and gel positions) as one frame; commit it last."""
        sim = sim or self.sim
        st = sim.state
        d = st.to_numpy()
        n = d["length"].shape[0]
        d["radius"] = np.full(n, sim.model.params.cell.radius)
        stress = sim.model.has("stress")
        if stress:
            from .stress import cell_stress

            d["stress"], d["stress_viscous"] = cell_stress(sim)
        f = self.f
        k = self.nframes
        cg = f["cells"]
        off = cg["length"].shape[0]
        for name in cg.keys():
            ds = cg[name]
            ds.resize(off + n, axis=0)
            ds[off:off + n] = d[name]
        gi = -1
        if sim.gel is not None and self.gel_every and k % self.gel_every == 0:
            ds = f["gel/position"]
            gi = ds.shape[0]
            ds.resize(gi + 1, axis=0)
            ds[gi] = sim.gel.x.numpy().astype(np.float32)
            if stress:
                from .stress import gel_particle_stress

                ds = f["gel/stress"]
                ds.resize(gi + 1, axis=0)
                ds[gi] = gel_particle_stress(sim.gel)
        fr = f["frames"]
        for name, v in (("time", st.time), ("step", st.steps), ("count", n), ("offset", off), ("gel_index", gi)):
            fr[name].resize(k + 1, axis=0)
            fr[name][k] = v
        f.flush()
        fr["committed"][0] = k + 1
        f.flush()
        self.nframes = k + 1
        if self.checkpoint_every and self.nframes % self.checkpoint_every == 0:
            self.write_checkpoint(sim)

    # -- checkpoints
    def write_checkpoint(self, sim=None):
        """Everything needed to continue exactly: full-capacity state arrays in the model's
        precision, counters, clock, gel positions and velocities (the network and the RNG
        need nothing: the network is stored once and the noise is keyed by seed, id and step)."""
        sim = sim or self.sim
        ck = self.f["checkpoint"]
        steps = ck["step"][()]
        s = int(np.argmin(steps))
        ck["step"][s] = -1
        self.f.flush()
        g = ck[f"slot{s}"]
        st = sim.state
        for name in _CK_CELLS:
            v = getattr(st, name).numpy()
            ds = g[name]
            if ds.shape[0] != v.shape[0]:
                ds.resize(v.shape[0], axis=0)
            ds[...] = v
        ints = [int(getattr(st, name).numpy()[0]) for name in _CK_INTS] + [st.capacity]
        g["ints"][...] = np.array(ints, dtype=np.int64)
        g["clock"][...] = st.clock.numpy()
        gel = sim.gel
        if gel is not None:
            for name in _CK_GEL:
                g["gel_" + name][...] = getattr(gel, name).numpy()
            for name in _CK_GEL_ONE:
                g["gel_" + name][...] = getattr(gel, name).numpy()
        self.f.flush()
        ck["frame"][s] = self.nframes
        ck["step"][s] = ints[2]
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
    """One frame: ``.time`` [s], ``.step``, ``.cells`` (dict of numpy arrays, see CELL_FIELDS),
    ``.gel`` (dict with ``position`` (m, 3) float32 [µm]) or None."""

    def __init__(self, f, k: int, offset: int, count: int, time: float, step: int, gel_index: int = -1):
        self._f, self.index, self._gi = f, k, gel_index
        self._rows = slice(offset, offset + count)
        self.time, self.step, self.count = time, step, count

    @property
    def cells(self) -> dict:
        g = self._f["cells"]
        return {name: g[name][self._rows] for name in g.keys()}

    @property
    def gel(self) -> dict | None:
        if "gel" not in self._f or self._gi < 0:
            return None
        g = self._f["gel"]
        return {k: g[k][self._gi] for k in ("position", "stress") if k in g}

    def __repr__(self):
        return f"Frame({self.index}, t = {self.time:.1f} s, {self.count} cells)"


class Run:
    """A run file opened for reading (also while it is written or after a crash):
    ``.frames`` (a sequence of ``Frame``), ``.scene`` (the ``Scene`` as run), ``.parameters``,
    ``.effects``, ``.attrs``."""

    def __init__(self, path):
        h5py = _h5()
        self.path = Path(path)
        try:
            self.f = h5py.File(path, "r", libver="latest", swmr=True)
        except OSError as e:
            raise ValueError(f"{path} cannot be opened as a run file: {e}") from None
        if self.f.attrs.get("format") != FORMAT:
            self.f.close()
            raise ValueError(f"{path} is not a warpfilm run file")
        if int(self.f.attrs["format_version"]) != FORMAT_VERSION:
            v = int(self.f.attrs["format_version"])
            self.f.close()
            raise ValueError(f"{path} has run-file format {v}; this warpfilm reads format {FORMAT_VERSION}")
        self._load_index()

    def _load_index(self):
        fr = self.f["frames"]
        for name in ("committed", "time", "step", "count", "offset", "gel_index"):
            fr[name].refresh()
        k = int(fr["committed"][0])
        self._time = fr["time"][:k]
        self._step = fr["step"][:k]
        self._count = fr["count"][:k]
        self._offset = fr["offset"][:k]
        self._gel_index = fr["gel_index"][:k]
        for name in self.f["cells"]:
            self.f["cells"][name].refresh()
        if "gel" in self.f:
            for k in ("position", "stress"):
                if k in self.f["gel"]:
                    self.f["gel"][k].refresh()

    def refresh(self):
        """Re-read the frame index (a run still being written)."""
        self._load_index()

    @property
    def frames(self) -> list:
        return [Frame(self.f, k, int(self._offset[k]), int(self._count[k]), float(self._time[k]), int(self._step[k]),
                      int(self._gel_index[k])) for k in range(len(self._time))]

    @property
    def times(self) -> np.ndarray:
        return self._time.copy()

    @property
    def scene(self):
        """The scene as run (overrides applied): a ``warpfilm.scene.Scene``."""
        from .scene import scene_from_dict

        return scene_from_dict(json.loads(self.f.attrs["scene_data"]), str(self.f.attrs["scene"]))

    @property
    def parameters(self) -> dict:
        return json.loads(self.f.attrs["parameters"])

    @property
    def effects(self) -> list:
        return json.loads(self.f.attrs["effects"])

    @property
    def settings(self) -> dict:
        return json.loads(self.f.attrs["run_settings"])

    @property
    def attrs(self) -> dict:
        return dict(self.f.attrs)

    def checkpoint(self) -> dict | None:
        """The newest valid checkpoint as numpy arrays (None if there is none)."""
        ck = self.f["checkpoint"]
        steps = ck["step"][()]
        s = int(np.argmax(steps))
        if steps[s] < 0:
            return None
        g = ck[f"slot{s}"]
        out = {name: g[name][()] for name in g.keys()}
        out["frame"] = int(ck["frame"][s])
        out["ints"] = dict(zip(_CK_INTS + ("capacity",), (int(v) for v in out["ints"])))
        return out

    def gel_network(self) -> dict | None:
        """The gel network as built (ELL arrays unpacked to their slot layout), or None."""
        if "gel" not in self.f:
            return None
        net = self.f["gel/network"]
        out = {k: net[k][()] for k in ("x_ref", "anchor", "ymod", "bond_n", "ang_n")}
        for count, names in (("bond_n", ("bond_j", "bond_l0")), ("ang_n", ("ang_ab", "ang_c0"))):
            n = out[count]
            for name in names:
                ds = net[name]
                a = np.zeros((n.shape[0], int(ds.attrs["slots"])), dtype=ds.dtype)
                a[np.arange(a.shape[1])[None, :] < n[:, None]] = ds[()]
                out[name] = a
        return out

    def close(self):
        if self.f:
            self.f.close()
            self.f = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_run(path) -> Run:
    """Open a run file for reading: ``warpfilm.open_run("run.h5").frames[-1].cells["position"]``."""
    return Run(path)


def restore(sim, ck: dict):
    """Put a checkpoint (``Run.checkpoint()``) into a freshly built simulation."""
    import warp as wp

    ints = ck["ints"]
    sim.reallocate(ints["capacity"])
    for st in sim.states:
        for name in ("x", "n", "length", "u", "omega"):
            getattr(st, name).assign(ck[name])
    st = sim.state
    for name in ("gamma", "cell_id", "parent_id"):
        getattr(st, name).assign(ck[name])
    for name in _CK_INTS:
        dt = np.int64 if name == "step" else np.int32
        getattr(st, name).assign(np.array([ints[name]], dtype=dt))
    st.clock.assign(ck["clock"])
    st.error.zero_()
    gel = sim.gel
    if gel is not None:
        for name in _CK_GEL:
            getattr(gel, name).assign(ck["gel_" + name])
        for name in _CK_GEL_ONE:
            getattr(gel, name).assign(ck["gel_" + name])
    wp.synchronize_device(sim.model.device)
    sim.check()


def prepare_resume(path, frames: int):
    """Make ``path`` writable again with exactly ``frames`` committed frames: truncate in place
    when the file was closed cleanly; otherwise (a killed writer leaves HDF5's open-for-write
    flag) copy it into a new file and replace the old one."""
    h5py = _h5()
    path = Path(path)
    try:
        f = h5py.File(path, "r+", libver="latest")
    except OSError:
        tmp = path.with_name(path.name + ".repair")
        with h5py.File(path, "r", libver="latest", swmr=True) as src, h5py.File(tmp, "w", libver="latest") as dst:
            for k, v in src.attrs.items():
                dst.attrs[k] = v
            for name in src:
                src.copy(src[name], dst, name=name)
        os.replace(tmp, path)
        f = h5py.File(path, "r+", libver="latest")
    fr = f["frames"]
    rows = int(fr["offset"][frames - 1] + fr["count"][frames - 1]) if frames > 0 else 0
    gi = fr["gel_index"][:frames]
    gel_rows = int(gi.max()) + 1 if frames > 0 and gi.max() >= 0 else 0
    for name in ("time", "step", "count", "offset", "gel_index"):
        fr[name].resize(frames, axis=0)
    for name in f["cells"]:
        f["cells"][name].resize(rows, axis=0)
    if "gel" in f:
        for k in ("position", "stress"):
            if k in f["gel"]:
                f["gel"][k].resize(gel_rows, axis=0)
    fr["committed"][0] = frames
    f.flush()
    return f
