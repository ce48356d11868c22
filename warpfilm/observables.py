"""Two analysis objects that ``warpfilm.analysis`` does not have yet (same freud style:
construct with parameters, ``.compute(frame)`` returns self, results are read-only
properties): the fraction of cells touching the glass and the gel's displacement next to
the biofilm. Used by the study layer (``warpfilm.study``); lengths in µm.
"""
from __future__ import annotations

import numpy as np

__all__ = ["GelDisplacement", "OnGlass"]


class OnGlass:
    """Fraction of cells on the glass: a cell counts when the lowest point of its
    spherocylinder, z_c − (L/2)|n_z| − R, lies within ``tolerance`` [µm] of z = 0 (below it
    too: cells in contact overlap the substrate by their elastic indentation)."""

    def __init__(self, tolerance: float = 0.1):
        self.tolerance = tolerance
        self._done = False

    def compute(self, frame):
        c = frame.cells
        pos, d = np.asarray(c["position"], dtype=np.float64), np.asarray(c["director"], dtype=np.float64)
        L, R = np.asarray(c["length"], dtype=np.float64), np.asarray(c["radius"], dtype=np.float64)
        self._lowest = pos[:, 2] - 0.5 * L * np.abs(d[:, 2]) - R
        self._on = self._lowest <= self.tolerance
        self._done = True
        return self

    def _need(self):
        if not self._done:
            raise RuntimeError("OnGlass: call .compute(frame) first")

    @property
    def lowest(self) -> np.ndarray:
        """(n,) height of each cell's lowest point [µm]."""
        self._need()
        a = self._lowest.view()
        a.flags.writeable = False
        return a

    @property
    def on_glass(self) -> np.ndarray:
        """(n,) bool, the cell touches the glass."""
        self._need()
        a = self._on.view()
        a.flags.writeable = False
        return a

    @property
    def fraction(self) -> float:
        """Fraction of cells on the glass (NaN without cells)."""
        self._need()
        return float(self._on.mean()) if len(self._on) else float("nan")


class GelDisplacement:
    """Mean displacement [µm] of the gel particles next to the biofilm since a reference
    frame: the particles whose reference position lies within ``radius`` [µm] of ``centre``
    (by default the seed void plus 2 µm, i.e. the first layers of gel around the seed)."""

    def __init__(self, reference_positions, centre, radius: float):
        self.x0 = np.asarray(reference_positions, dtype=np.float64)
        self.centre = np.asarray(centre, dtype=np.float64)
        self.radius = float(radius)
        self.near = np.linalg.norm(self.x0 - self.centre, axis=1) < self.radius
        self._mean = None

    def compute(self, frame):
        g = frame.gel
        if g is None:
            raise KeyError("the frame holds no gel positions (scene without gel, or gel_every skipped this frame)")
        x = np.asarray(g["position"], dtype=np.float64)
        disp = np.linalg.norm(x - self.x0, axis=1)
        self._mean = float(disp[self.near].mean()) if self.near.any() else float("nan")
        return self

    @property
    def mean(self) -> float:
        """Mean displacement of the particles next to the biofilm [µm]."""
        if self._mean is None:
            raise RuntimeError("GelDisplacement: call .compute(frame) first")
        return self._mean
