"""This machine's stepping rates, measured by a small calibration run and cached per machine
and commit, for the wall-time estimates of ``warpfilm run --check`` (``runner.estimate_wall``).

``warpfilm.measure.calibrate(device)`` times, on ``device`` (this module holds the cache only, so
that the runner's estimates read it without importing what runs scenes):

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
from pathlib import Path

__all__ = ["cache_dir", "cache_path", "identity", "load", "machine_label", "save"]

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
