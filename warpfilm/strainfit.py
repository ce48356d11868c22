"""The central strain of a compressed gel: one fit, used by the tests and the benchmarks.

``central_strain(x_ref, x, free, centre, half_width)`` is the slope of the displacement
u_x = x_x − x_ref,x against x_ref,x (least squares, a straight line with an offset) over the
free (unanchored) gel particles whose reference position lies within ``half_width`` [µm] of
``centre`` in x and in y — the place a biofilm grows. Under a uniform biaxial strain ε of the
anchors a gel that follows them affinely gives ε; one that lags gives less in magnitude
(docs/model.md §12, the Decision on ``compression.interior``; benchmarks/compression_lag.py).
"""
from __future__ import annotations

import numpy as np

__all__ = ["central_strain"]


def central_strain(x_ref, x, free, centre=(0.0, 0.0, 0.0), half_width: float = 10.0, axis: int = 0) -> float:
    """Slope d u_axis / d x_ref,axis [1] of the free particles with |x_ref − centre| ≤
    ``half_width`` [µm] in both x and y. ``x_ref``, ``x``: (m, 3) reference and current positions
    [µm]; ``free``: (m,) bool (or 0/1), the particles not anchored; ``axis``: 0 (x) or 1 (y).
    Raises ValueError naming the window when fewer than two particles lie in it."""
    xr = np.asarray(x_ref, dtype=np.float64)
    u = np.asarray(x, dtype=np.float64) - xr
    if xr.ndim != 2 or xr.shape[1] != 3 or u.shape != xr.shape:
        raise ValueError(f"central_strain: x_ref and x must both be (m, 3) arrays, got {xr.shape} and {u.shape}")
    if axis not in (0, 1):
        raise ValueError(f"central_strain: axis = {axis}: must be 0 (x) or 1 (y)")
    if not half_width > 0:
        raise ValueError(f"central_strain: half_width = {half_width} um: must be > 0")
    c = np.asarray(centre, dtype=np.float64)
    sel = np.asarray(free, dtype=bool) & np.all(np.abs(xr[:, :2] - c[:2]) <= half_width, axis=1)
    if int(sel.sum()) < 2 or np.ptp(xr[sel, axis]) == 0.0:
        raise ValueError(f"central_strain: {int(sel.sum())} free particles within {half_width} um of "
                         f"({c[0]:g}, {c[1]:g}) in x and y: need at least two at different x_ref (widen half_width)")
    return float(np.polyfit(xr[sel, axis], u[sel, axis], 1)[0])
