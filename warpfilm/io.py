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

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from . import __version__
from .lock import RunFileError
from .model import CHECKPOINT_CELLS, CHECKPOINT_INTS

FORMAT = "warpfilm-run"
FORMAT_VERSION = 2



_SIGNATURE = b"\x89HDF\r\n\x1a\n"
#: metadata read attempts of a SWMR reader: HDF5 retries a failed checksum with exponential
#: back-off (1 ns doubling, capped at an hour; its default of 100 attempts is hours on a
#: damaged file). 28 attempts wait ~0.27 s in all, far longer than a writer's flush.
_SWMR_READ_ATTEMPTS = 28


def _check_file(path) -> int:
    """Fail in one line, before HDF5 sees it, on a path that cannot be a complete run file:
    missing, a folder, no HDF5 signature, or shorter than its superblock's end-of-file
    address (a truncated copy: HDF5's SWMR reader skips that check and can then wait
    forever). Returns the superblock version."""
    p = Path(path)
    if not p.exists():
        raise RunFileError(f"{path}: no such run file")
    if p.is_dir():
        raise RunFileError(f"{path} is a folder, not a run file")
    size = p.stat().st_size
    with open(p, "rb") as fh:
        base, off = None, 0
        while off + 8 <= size:  # the superblock sits at 0, 512, 1024, 2048, ... (after a user block)
            fh.seek(off)
            if fh.read(8) == _SIGNATURE:
                base = off
                break
            off = 512 if off == 0 else 2 * off
        if base is None:
            raise RunFileError(f"{path} is not a run file: not an HDF5 file ({size} bytes, no HDF5 signature)")
        head = fh.read(48)
    if not head:
        raise RunFileError(f"{path} is truncated: it ends inside the HDF5 superblock ({size} bytes)")
    version = head[0]
    if version >= 2:  # superblock v2/v3: version, offset size, length size, flags, base, ext, EOF, root, checksum
        so = head[1]
        if so not in (2, 4, 8) or len(head) < 4 + 3 * so:
            raise RunFileError(f"{path} is truncated or damaged: its HDF5 superblock is incomplete ({size} bytes)")
        base_addr = int.from_bytes(head[4:4 + so], "little")
        eof = int.from_bytes(head[4 + 2 * so:4 + 3 * so], "little")
        if base_addr + eof > size:
            raise RunFileError(f"{path} is truncated: {size} bytes on disk, its HDF5 superblock says "
                               f"{base_addr + eof} (an interrupted copy or download?)")
    return version


def _hdf5_library():
    """The HDF5 shared library h5py uses (for the one property h5py does not expose), or None."""
    import ctypes

    try:
        with open("/proc/self/maps") as fh:
            paths = {ln.split()[-1] for ln in fh if "libhdf5" in ln and "libhdf5_hl" not in ln and "/" in ln}
        for p in paths:
            lib = ctypes.CDLL(p)
            if hasattr(lib, "H5Pset_metadata_read_attempts"):
                return lib
    except OSError:
        pass
    return None


def _open_swmr_read(path):
    """``h5py.File(path, "r", libver="latest", swmr=True)`` with few metadata read attempts,
    so a damaged file fails in well under a second instead of retrying for hours."""
    import ctypes

    h5py = _h5()
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_LATEST, h5py.h5f.LIBVER_LATEST)
    fapl.set_fclose_degree(h5py.h5f.CLOSE_STRONG)
    lib = _hdf5_library()
    if lib is not None:
        lib.H5Pset_metadata_read_attempts(ctypes.c_int64(fapl.id), ctypes.c_uint(_SWMR_READ_ATTEMPTS))
    fid = h5py.h5f.open(os.fsencode(str(path)), h5py.h5f.ACC_RDONLY | h5py.h5f.ACC_SWMR_READ, fapl=fapl)
    return h5py.File(fid)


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


#: gel checkpoint arrays: "gel_" + name ← State.gel_x, gel_v; Control.anchor_disp, anchor_strain;
#: Gel.active_radius (the active region's R_act; run files before 2026-12-25 lack it)
CK_GEL = {"x": (3,), "v": (3,)}
CK_GEL_ONE = ("anchor_disp", "anchor_strain", "active_radius")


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
    """Writes frames and checkpoints of one world into a run file.

    ``RunWriter(path, model, scene=None, settings=None, capacity=64, overwrite=False)`` creates
    the file; ``model`` is the world's own model (its parameters, effects, precision, time step,
    gel network: a single-world ``Model``); ``capacity`` sizes the checkpoint's per-cell rows
    (they grow with the population); ``_file``: a run file reopened by ``prepare_resume``
    instead. ``settings`` are the run's cadence (duration [s], frame_interval [s], stop_count,
    checkpoint_every frames, gel_every frames).

    The writer is given data, never a simulation: ``write_frame(frame)`` takes a dict of host
    arrays (``Simulation.frame``), ``write_checkpoint(ck)`` the world's checkpoint
    (``Simulation.checkpoint``); ``gel_due`` says whether the next frame stores the gel."""

    def __init__(self, path, model, scene=None, settings: dict | None = None, *, capacity: int = 64,
                 overwrite: bool = False, _file=None):
        self.path = Path(path)
        h5py = _h5()
        settings = dict(settings or {})
        self.checkpoint_every = int(settings.get("checkpoint_every", 1))
        self.gel_every = int(settings.get("gel_every", 1))
        if _file is not None:
            self.f = _file
            self.f.swmr_mode = True
            self.nframes = int(self.f["frames/committed"][0])
            self.has_gel = "gel" in self.f
            return
        if self.path.exists() and not overwrite:
            raise FileExistsError(f"{self.path} exists: choose another --out or pass --overwrite")
        tmp = self.path.with_name(self.path.name + ".part")
        f = h5py.File(tmp, "w", libver="latest")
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
        for name, unit in (("time", "s"), ("step", "1"), ("count", "1"), ("offset", "1"), ("gel_index", "1"),
                           ("capped", "1")):
            _extendible(fr, name, "f8" if name == "time" else "i8", (), chunk_rows=256, unit=unit)
        cg = f.create_group("cells")
        for name, (dt, tr, unit) in cell_fields(model).items():
            _extendible(cg, name, dt, tr, unit=unit)
        gel = model.gel
        self.has_gel = gel is not None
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
            if gel.graded:  # the spacing field (the per-particle scale follows from it and x_ref)
                net.attrs["fine_region"] = json.dumps(dataclasses.asdict(gel.region))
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
        real = model.np_real
        for s in (0, 1):
            g = ck.create_group(f"slot{s}")
            for name, tr in CHECKPOINT_CELLS.items():
                dt = np.int32 if name in ("cell_id", "parent_id") else real
                _extendible(g, name, dt, tr, rows=capacity, chunk_rows=min(capacity, 1 << 16))
            g.create_dataset("ints", shape=(len(CHECKPOINT_INTS) + 1,), dtype="i8")
            g.create_dataset("clock", shape=(1,), dtype="f8")
            if gel is not None:
                for name, tr in CK_GEL.items():
                    g.create_dataset("gel_" + name, shape=(gel.count, *tr), dtype=real,
                                     chunks=(min(gel.count, 1 << 16), *tr))
                for name in CK_GEL_ONE:
                    g.create_dataset("gel_" + name, shape=(1, 3), dtype=real)
        f.swmr_mode = True
        f.flush()
        os.replace(tmp, self.path)
        self.f = f
        self.nframes = 0

    # -- frames
    @property
    def gel_due(self) -> bool:
        """Whether the next frame stores the gel (every ``gel_every``-th frame of a gel run)."""
        return self.has_gel and bool(self.gel_every) and self.nframes % self.gel_every == 0

    def gel_wanted(self, final: bool = False) -> bool:
        """Whether the next frame should carry the gel: when ``gel_due``, and at a run's last frame
        (``final``) whenever ``gel_every`` > 0, so the run's end always has its gel observables."""
        return self.gel_due or (final and self.has_gel and bool(self.gel_every))

    def write_frame(self, frame: dict, checkpoint=None):
        """Append one frame and commit it last: ``frame`` holds ``time`` [s], ``step``, ``cells``
        (a dict of the live cells' arrays, ``cell_fields``) and, for a frame that stores the gel
        (``gel_wanted``), ``gel_position`` (m, 3) [µm] and, with stress, ``gel_stress`` (m, 6) [Pa].
        ``checkpoint``: a callable giving the checkpoint written after every
        ``checkpoint_every``-th frame (``write_checkpoint``)."""
        d = frame["cells"]
        n = d["length"].shape[0]
        f = self.f
        k = self.nframes
        cg = f["cells"]
        off = cg["length"].shape[0]
        for name in cg.keys():
            ds = cg[name]
            ds.resize(off + n, axis=0)
            ds[off:off + n] = d[name]
        gi = -1
        if self.has_gel and "gel_position" in frame:
            ds = f["gel/position"]
            gi = ds.shape[0]
            ds.resize(gi + 1, axis=0)
            ds[gi] = frame["gel_position"]
            if "gel/stress" in f:
                ds = f["gel/stress"]
                ds.resize(gi + 1, axis=0)
                ds[gi] = frame["gel_stress"]
        fr = f["frames"]
        for name, v in (("time", frame["time"]), ("step", frame["step"]), ("count", n), ("offset", off),
                        ("gel_index", gi), ("capped", frame.get("capped", 0))):
            fr[name].resize(k + 1, axis=0)
            fr[name][k] = v
        f.flush()
        fr["committed"][0] = k + 1
        f.flush()
        self.nframes = k + 1
        if checkpoint is not None and self.checkpoint_every and self.nframes % self.checkpoint_every == 0:
            self.write_checkpoint(checkpoint())

    # -- checkpoints
    def write_checkpoint(self, ck: dict):
        """Everything needed to continue exactly (``Simulation.checkpoint``): full-capacity
        per-cell arrays in the model's precision (``CHECKPOINT_CELLS``), the counters ``ints``
        (``CHECKPOINT_INTS``), ``capacity``, the clock, gel positions and velocities and the control's
        anchor arrays (the network and the RNG need nothing: the network is stored once and the
        noise is keyed by seed, id and step)."""
        cks = self.f["checkpoint"]
        steps = cks["step"][()]
        s = int(np.argmin(steps))
        cks["step"][s] = -1
        self.f.flush()
        g = cks[f"slot{s}"]
        for name in CHECKPOINT_CELLS:
            v = ck[name]
            ds = g[name]
            if ds.shape[0] != v.shape[0]:
                ds.resize(v.shape[0], axis=0)
            ds[...] = v
        ints = [int(ck["ints"][name]) for name in CHECKPOINT_INTS] + [int(ck["ints"]["capacity"])]
        g["ints"][...] = np.array(ints, dtype=np.int64)
        g["clock"][...] = ck["clock"]
        if self.has_gel:
            for name in (*CK_GEL, *CK_GEL_ONE):
                if "gel_" + name in g:  # a file written before a field was added lacks it
                    g["gel_" + name][...] = ck["gel_" + name]
        self.f.flush()
        cks["frame"][s] = self.nframes
        cks["step"][s] = ints[2]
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
    ``.gel`` (dict with ``position`` (m, 3) float32 [µm]) or None, ``.capped`` (cell-steps the
    trust region ``numerics.displacement_cap`` limited from the run's start to this frame; −1 in
    files written before it was recorded)."""

    def __init__(self, f, k: int, offset: int, count: int, time: float, step: int, gel_index: int = -1,
                 capped: int = -1):
        self._f, self.index, self._gi = f, k, gel_index
        self._rows = slice(offset, offset + count)
        self.time, self.step, self.count, self.capped = time, step, count, capped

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
        self.f = None
        version = _check_file(path)
        try:
            # a run file always has a v3 superblock (libver latest, SWMR); older ones are another
            # program's, opened plainly so HDF5's own truncation check applies
            self.f = _open_swmr_read(path) if version >= 2 else h5py.File(path, "r")
        except (OSError, RuntimeError, ValueError) as e:
            raise RunFileError(f"{path} cannot be read as a run file: {_one_line(e)}") from None
        try:
            fmt = self.f.attrs.get("format")
            if isinstance(fmt, bytes):
                fmt = fmt.decode(errors="replace")
            if fmt != FORMAT:
                raise RunFileError(f"{path} is not a warpfilm run file: an HDF5 file without the attribute "
                                   f"format = {FORMAT!r} (written by another program?)")
            v = int(self.f.attrs.get("format_version", -1))
            if v > FORMAT_VERSION:
                sw = self.f.attrs.get("software_version", "?")
                raise RunFileError(f"{path} has run-file format {v} (written by warpfilm {sw}); this warpfilm "
                                   f"{__version__} reads format {FORMAT_VERSION}: upgrade warpfilm to read it")
            if v != FORMAT_VERSION:
                raise RunFileError(f"{path} has run-file format {v}; this warpfilm reads format {FORMAT_VERSION}")
            self._load_index()
        except RunFileError:
            self.close()
            raise
        except (OSError, RuntimeError, KeyError, ValueError, TypeError) as e:
            self.close()
            raise RunFileError(f"{path} is damaged or incomplete: {_one_line(e)}") from None

    def _load_index(self):
        fr = self.f["frames"]
        for name in ("committed", "time", "step", "count", "offset", "gel_index", "capped"):
            if name not in fr:
                continue
            fr[name].refresh()
        k = int(fr["committed"][0])
        self._time = fr["time"][:k]
        self._step = fr["step"][:k]
        self._count = fr["count"][:k]
        self._offset = fr["offset"][:k]
        self._gel_index = fr["gel_index"][:k]
        # cell-steps the trust region limited since the run started, per frame (older files: none)
        self._capped = fr["capped"][:k] if "capped" in fr else np.full(k, -1, dtype=np.int64)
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
                      int(self._gel_index[k]), int(self._capped[k])) for k in range(len(self._time))]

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
        out["ints"] = dict(zip(CHECKPOINT_INTS + ("capacity",), (int(v) for v in out["ints"])))
        return out

    def lineage(self) -> tuple[np.ndarray, np.ndarray]:
        """(ids, parent ids) of every cell stored in the committed frames, each id once."""
        if not len(self._count):
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        rows = int(self._offset[-1] + self._count[-1])
        ids = self.f["cells/id"][:rows].astype(np.int64)
        par = self.f["cells/parent_id"][:rows].astype(np.int64)
        ids, first = np.unique(ids, return_index=True)
        return ids, par[first]

    def gel_reference(self) -> dict | None:
        """The gel's reference (stress-free, as built) positions ``x_ref`` (m, 3) [µm], local
        modulus factor ``ymod`` (m,) and ``anchor`` bit mask (m,), or None without a gel."""
        if "gel" not in self.f:
            return None
        net = self.f["gel/network"]
        return {k: net[k][()] for k in ("x_ref", "ymod", "anchor")}

    def gel_network(self) -> dict | None:
        """The gel network as built (ELL arrays unpacked to their slot layout), or None."""
        if "gel" not in self.f:
            return None
        net = self.f["gel/network"]
        out = {k: net[k][()] for k in ("x_ref", "anchor", "ymod", "bond_n", "ang_n")}
        if "fine_region" in net.attrs:  # a graded network (warpfilm.grading.FineRegion's fields)
            out["region"] = json.loads(net.attrs["fine_region"])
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


def _one_line(e) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def open_run(path) -> Run:
    """Open a run file for reading: ``warpfilm.open_run("run.h5").frames[-1].cells["position"]``."""
    return Run(path)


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
        with _open_swmr_read(path) as src, h5py.File(tmp, "w", libver="latest") as dst:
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
    for name in ("time", "step", "count", "offset", "gel_index", "capped"):
        if name in fr:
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
