"""Division events of a run and what the two daughters do next (docs/reproduction.md claim 9).

At a division both daughters get new ids and the mother's id as ``parent_id`` (kernels/
population.py), so a division is two ids that share a parent and first appear in the same
frame. ``Divisions(window_s, unstable_deg).compute(frames)`` follows each pair over the frames
within ``window_s`` after its first one (or until either daughter divides again) and records per
frame: the time since the first frame, the angle between the daughters' axes θ = arccos|n̂₁·n̂₂|
[deg], their lengths [µm], rotation speeds |ω| [deg/min] and, where the frames carry stress,
τ_eq [Pa]. An event is **unstable** when θ reaches ``unstable_deg`` within the window (the
daughters leave the collinear configuration they are born in: one turns away, buckles or stands
up), **stable** otherwise; events whose window the run does not cover are left out (``open``).
A frame is anything with ``.time`` [s] and ``.cells`` holding ``id``, ``parent_id``,
``director``, ``length``, ``position`` and optionally ``angular_velocity`` (rad/s) and ``stress``
(Pa) — a ``warpfilm.io.Frame``. Frames should be ≤ 5 min apart (``run.frame_interval=300``) for
the first minutes after a division to be seen at all.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Divisions", "DivisionEvent"]

#: frames land on whole steps (300 s at Δt = 1.8 s is 300.6 s), so a frame within 1 % of the
#: window's end counts as at it
WINDOW_SLACK = 0.01


@dataclass
class DivisionEvent:
    """One division: ``time`` [s] of the first frame with both daughters, ``parent`` and the
    two daughter ids, ``position`` [µm] of their midpoint then, and per-frame traces (index 0 =
    that first frame): ``t`` [s since it], ``theta_deg``, ``length`` (k, 2) [µm], ``omega_deg_min``
    (k, 2), ``tau_eq`` (k, 2) [Pa] (NaN without stress), ``tilt_deg`` (k, 2) (axis against the
    plane z = const). ``state``: "unstable", "stable" or "open" (window not covered)."""

    time: float
    parent: int
    daughters: tuple
    position: np.ndarray
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    theta_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    length: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    omega_deg_min: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    tau_eq: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    tilt_deg: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    state: str = "open"

    @property
    def max_theta_deg(self) -> float:
        return float(np.max(self.theta_deg)) if len(self.theta_deg) else float("nan")


def _tau_eq(s):
    s = 0.5 * (s + s.T)
    dev = s - np.trace(s) / 3.0 * np.eye(3)
    return float(math.sqrt(1.5 * float(np.sum(dev * dev))))


class Divisions:
    """Division events of a list of frames and their classification (module docstring).

    ``window_s``: how long after the first frame each pair is followed [s] (default 1200 s, a
    third of the model's doubling time); ``unstable_deg``: the daughters' axis angle that makes
    an event unstable (default 30°)."""

    def __init__(self, window_s: float = 1200.0, unstable_deg: float = 30.0):
        if not window_s > 0:
            raise ValueError(f"Divisions: window_s = {window_s!r} is not allowed: expected > 0 s")
        if not 0.0 < unstable_deg <= 90.0:
            raise ValueError(f"Divisions: unstable_deg = {unstable_deg!r} is not allowed: expected 0 < value <= 90")
        self.window_s, self.unstable_deg = float(window_s), float(unstable_deg)
        self.events: list[DivisionEvent] = []

    def compute(self, frames) -> "Divisions":
        frames = list(frames)
        index = []  # per frame: id -> row
        for fr in frames:
            c = fr.cells
            if "id" not in c or "parent_id" not in c:
                raise KeyError("Divisions: the frames carry no cell ids (cells/id, cells/parent_id)")
            index.append({int(i): k for k, i in enumerate(np.asarray(c["id"]))})
        self.events = []
        for f in range(1, len(frames)):
            c = frames[f].cells
            new = [i for i in index[f] if i not in index[f - 1]]
            by_parent = {}
            for i in new:
                p = int(c["parent_id"][index[f][i]])
                if p >= 0:
                    by_parent.setdefault(p, []).append(i)
            for p, ds in sorted(by_parent.items()):
                if len(ds) == 2:
                    self.events.append(self._follow(frames, index, f, p, tuple(sorted(ds))))
        return self

    def _follow(self, frames, index, f0, parent, ds) -> DivisionEvent:
        t0 = float(frames[f0].time)
        rows = [index[f0][d] for d in ds]
        c0 = frames[f0].cells
        ev = DivisionEvent(t0, parent, ds, np.mean(np.asarray(c0["position"])[rows], axis=0))
        t, th, ln, om, tau, tilt = [], [], [], [], [], []
        covered = False
        reach = self.window_s * (1.0 + WINDOW_SLACK)
        for f in range(f0, len(frames)):
            dt = float(frames[f].time) - t0
            if dt > reach:
                covered = True
                break
            if not all(d in index[f] for d in ds):  # a daughter divided again (or left): the pair ends
                covered = True
                break
            c = frames[f].cells
            r = [index[f][d] for d in ds]
            n = np.asarray(c["director"], dtype=float)[r]
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            t.append(dt)
            th.append(math.degrees(math.acos(min(1.0, abs(float(n[0] @ n[1]))))))
            ln.append(np.asarray(c["length"], dtype=float)[r])
            w = np.asarray(c["angular_velocity"], dtype=float)[r] if "angular_velocity" in c else np.full((2, 3), np.nan)
            om.append(np.degrees(np.linalg.norm(w, axis=1)) * 60.0)
            s = np.asarray(c["stress"], dtype=float)[r] if "stress" in c else None
            tau.append([_tau_eq(s[0]), _tau_eq(s[1])] if s is not None else [np.nan, np.nan])
            tilt.append(np.degrees(np.arcsin(np.clip(np.abs(n[:, 2]), 0.0, 1.0))))
            if dt >= self.window_s * (1.0 - WINDOW_SLACK):
                covered = True
        ev.t, ev.theta_deg = np.array(t), np.array(th)
        ev.length, ev.omega_deg_min = np.array(ln).reshape(-1, 2), np.array(om).reshape(-1, 2)
        ev.tau_eq, ev.tilt_deg = np.array(tau).reshape(-1, 2), np.array(tilt).reshape(-1, 2)
        if len(th) and max(th) >= self.unstable_deg:
            ev.state = "unstable"  # reached within the frames seen, whatever the coverage
        elif covered:
            ev.state = "stable"
        return ev

    def counts(self) -> dict:
        """Events per state."""
        out = {"unstable": 0, "stable": 0, "open": 0}
        for e in self.events:
            out[e.state] += 1
        return out

    def unstable_fraction(self) -> float:
        """unstable / (unstable + stable); NaN when no event is decided."""
        c = self.counts()
        n = c["unstable"] + c["stable"]
        return c["unstable"] / n if n else float("nan")
