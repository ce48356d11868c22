"""The calibration run of ``warpfilm run --check --calibrate``: this machine's stepping rates,
measured by small runs and cached by ``warpfilm.calibration`` (the module docstring there says
what is timed and how it is keyed)."""
from __future__ import annotations

import json
import sys
import time

from . import calibration as cache  # the sizes are read from it at call time (tests shorten them)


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
    return _per_step(sim, cache.CELL_STEPS), len(pos)


def _gel(device, half: float):
    from .runner import build_scene
    from .scene import load_scene

    sc = load_scene("g2-small", [f"box.lo=[{-half}, {-half}, 0.0]", f"box.hi=[{half}, {half}, {half}]"])
    t0 = time.perf_counter()
    model, sim = build_scene(sc, device=device)
    build = time.perf_counter() - t0
    return _per_step(sim, cache.GEL_STEPS), int(sim.gel.count), build


def _fit(x, y):
    """Intercept and slope of a straight line through two points (the slope ≥ 0)."""
    (x0, y0), (x1, y1) = (x[0], y[0]), (x[1], y[1])
    b = max((y1 - y0) / (x1 - x0), 0.0)
    return max(y0 - b * x0, 0.0), b


def calibrate(device: str = "cpu", stream=sys.stderr) -> dict:
    """Measure this machine's rates on ``device`` (module docstring; about 30 s on a 2-core CPU),
    cache them (``save``) and return them."""
    from .runner import RATES, _loglog

    ident = cache.identity(device)
    stream.write(f"warpfilm: calibrating {cache.machine_label(ident)} (a few small runs, once per machine and commit)\n")
    t_all = time.perf_counter()
    c1, n1 = _cells(device, 1)
    c2, n2 = _cells(device, cache.CELLS_PACKED)
    t_step, t_cell = _fit((n1, n2), (c1, c2))
    gels = [_gel(device, h) for h in cache.GEL_HALF_WIDTHS]
    # the gel scenes' step holds one cell: take its cell cost off
    g_step, t_particle = _fit([g[1] for g in gels], [g[0] - t_cell for g in gels])
    ref = RATES["cpu"]["build"]
    scale = sum(g[2] / _loglog(ref, g[1]) for g in gels) / len(gels)
    rates = {"identity": ident, "measured": time.strftime("%Y-%m-%d %H:%M:%S"),
             "cells": {"t_step": t_step, "t_cell": t_cell, "samples": [[n1, c1], [n2, c2]]},
             "gel": {"t_step": g_step, "t_particle": t_particle, "build_scale": scale,
                     "samples": [[g[1], g[0], g[2]] for g in gels]},
             "calibration_s": time.perf_counter() - t_all}
    p = cache.save(rates)
    stream.write(f"warpfilm: calibrated in {rates['calibration_s']:.0f} s: a step {t_step * 1e3:.3g} ms + "
                 f"{t_cell * 1e6:.3g} us per cell; with a gel {g_step * 1e3:.3g} ms + {t_particle * 1e9:.3g} ns per "
                 f"particle; gel builds {scale:.2f}x the reference table; cached in {p}\n")
    return rates
