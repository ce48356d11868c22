"""This machine's stepping rates, measured by a small calibration run and cached per machine
and commit, for the wall-time estimates of ``warpfilm run --check`` (``runner.estimate_wall``).

``calibrate(device)`` times, on ``device``:

- the cell model: the ``colony`` scene with 1 and with 64 seed cells packed side by side on
  the glass (8 × 8, touching: the contacts of a dense colony), 1000 steps each after a
  warm-up → a step costs ``t_step`` + n · ``t_cell`` [s] (n live cells);
- the gel: the ``g2-small`` scene in boxes of about 8 600 and 40 000 particles (its own) with its one
  seed cell, 100 steps each after a warm-up → ``gel_t_step`` + m · ``t_particle`` [s] per step
  (m particles; the cells' n · ``t_cell`` on top), and each gel's build time → ``build_scale``,
  this machine's build time over the reference table's (``runner.RATES``) at those sizes.

The result is stored as JSON in ``cache_dir()`` (``$WARPFILM_CACHE_DIR``, else
``$XDG_CACHE_HOME/warpfilm``, else ``~/.cache/warpfilm``) under a key made of everything the
rates depend on (``identity``: host name, CPU model, device name, warpfilm version and git
commit); ``load(device)`` returns it for this machine's key and None otherwise (another machine,
device or commit: a new calibration is needed). Kernel compilation is not timed (warm-ups).
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import socket
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["cache_dir", "cache_path", "calibrate", "identity", "load", "machine_label", "save"]

#: the calibration's sizes: packed seed cells (8 × 8) and the gel boxes' half widths [µm]
CELLS_PACKED = 8
GEL_HALF_WIDTHS = (12.0, 20.0)
CELL_STEPS, GEL_STEPS = 1000, 100


def cache_dir() -> Path:
    d = os.environ.get("WARPFILM_CACHE_DIR")
    if d:
        return Path(d)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "warpfilm"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


@functools.lru_cache(maxsize=None)
def _commit() -> str:
    try:
        here = Path(__file__).resolve().parent
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                             text=True, timeout=5)
        return out.stdout.strip() or "no git commit"
    except (OSError, subprocess.SubprocessError):
        return "no git commit"


def _device_name(device: str) -> str:
    if str(device).startswith("cpu"):
        return "cpu"
    import warp as wp

    return f"{device} {wp.get_device(device).name}"


def identity(device: str = "cpu") -> dict:
    """What the rates depend on: host name, CPU model, the device (``cpu`` or ``cuda:N <name>``),
    warpfilm's version and git commit."""
    from . import __version__

    return {"host": socket.gethostname(), "cpu": _cpu_model(), "device": _device_name(device),
            "warpfilm": __version__, "commit": _commit()}


def _key(ident: dict) -> str:
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:16]


def cache_path(ident: dict) -> Path:
    return cache_dir() / f"rates-{_key(ident)}.json"


def machine_label(ident: dict) -> str:
    return f"{ident['host']}, {ident['cpu']}, device {ident['device']}, warpfilm {ident['warpfilm']} ({ident['commit']})"


def load(device: str = "cpu", ident: dict | None = None) -> dict | None:
    """The cached rates of this machine, device and commit, or None (never measured here, or
    measured by other code or on another machine: its key differs)."""
    ident = identity(device) if ident is None else ident
    try:
        d = json.loads(cache_path(ident).read_text())
    except (OSError, ValueError):
        return None
    return d if d.get("identity") == ident else None


def save(rates: dict) -> Path:
    p = cache_path(rates["identity"])
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(rates, indent=1))
    os.replace(tmp, p)
    return p


def _per_step(sim, steps: int) -> float:
    import warp as wp

    ci = sim.model.params.numerics.check_interval
    sim.step(2 * ci)  # warm-up: kernel loading, graph capture
    wp.synchronize_device(sim.model.device)
    t0 = time.perf_counter()
    sim.step(steps)
    sim.check()
    wp.synchronize_device(sim.model.device)
    return (time.perf_counter() - t0) / steps


def _cells(device, n_side: int):
    import numpy as np

    from .runner import build_scene
    from .scene import load_scene

    sc = load_scene("colony")
    R, L = sc.params.cell.radius, float(sc.seeds["length"])
    z = float(sc.seeds["position"][0][2])
    if n_side == 1:
        pos = [[0.0, 0.0, z]]
    else:
        g = np.arange(n_side) - 0.5 * (n_side - 1)
        pos = [[float(i * (L + 2 * R)), float(j * 2 * R), z] for i in g for j in g]
    sc = load_scene("colony", [f"seed.position={json.dumps(pos)}"])
    model, sim = build_scene(sc, device=device)
    return _per_step(sim, CELL_STEPS), len(pos)


def _gel(device, half: float):
    from .runner import build_scene
    from .scene import load_scene

    sc = load_scene("g2-small", [f"box.lo=[{-half}, {-half}, 0.0]", f"box.hi=[{half}, {half}, {half}]"])
    t0 = time.perf_counter()
    model, sim = build_scene(sc, device=device)
    build = time.perf_counter() - t0
    return _per_step(sim, GEL_STEPS), int(sim.gel.count), build


def _fit(x, y):
    """Intercept and slope of a straight line through two points (the slope ≥ 0)."""
    (x0, y0), (x1, y1) = (x[0], y[0]), (x[1], y[1])
    b = max((y1 - y0) / (x1 - x0), 0.0)
    return max(y0 - b * x0, 0.0), b


def calibrate(device: str = "cpu", stream=sys.stderr) -> dict:
    """Measure this machine's rates on ``device`` (module docstring; about 30 s on a 2-core CPU),
    cache them (``save``) and return them."""
    from .runner import RATES, _loglog

    ident = identity(device)
    stream.write(f"warpfilm: calibrating {machine_label(ident)} (a few small runs, once per machine and commit)\n")
    t_all = time.perf_counter()
    c1, n1 = _cells(device, 1)
    c2, n2 = _cells(device, CELLS_PACKED)
    t_step, t_cell = _fit((n1, n2), (c1, c2))
    gels = [_gel(device, h) for h in GEL_HALF_WIDTHS]
    # the gel scenes' step holds one cell: take its cell cost off
    g_step, t_particle = _fit([g[1] for g in gels], [g[0] - t_cell for g in gels])
    ref = RATES["cpu"]["build"]
    scale = sum(g[2] / _loglog(ref, g[1]) for g in gels) / len(gels)
    rates = {"identity": ident, "measured": time.strftime("%Y-%m-%d %H:%M:%S"),
             "cells": {"t_step": t_step, "t_cell": t_cell, "samples": [[n1, c1], [n2, c2]]},
             "gel": {"t_step": g_step, "t_particle": t_particle, "build_scale": scale,
                     "samples": [[g[1], g[0], g[2]] for g in gels]},
             "calibration_s": time.perf_counter() - t_all}
    p = save(rates)
    stream.write(f"warpfilm: calibrated in {rates['calibration_s']:.0f} s: a step {t_step * 1e3:.3g} ms + "
                 f"{t_cell * 1e6:.3g} us per cell; with a gel {g_step * 1e3:.3g} ms + {t_particle * 1e9:.3g} ns per "
                 f"particle; gel builds {scale:.2f}x the reference table; cached in {p}\n")
    return rates
