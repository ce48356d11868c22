"""Evaluation API: energies, forces and moments of each interaction term for given
configurations, computed by the same ``@wp.func`` code as the simulation, on any device,
in float32 or float64. Units: µm in, pN·µm (energy), pN (force), pN·µm (moment) out.

    >>> import numpy as np, warpfilm as wf
    >>> x = np.array([[0, 0, 0], [0, 1.5, 0]]); n = np.array([[1, 0, 0], [1, 0, 0]])
    >>> ev = wf.evaluate_cell_contact(x, n, [2.0, 2.0])
    >>> ev.force[0]   # pN, on cell 0 (pushed to -y)

``evaluate_cell_gel`` does the same for cells against gel particles (its docstring has an
example that the tests run).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from .kernels.geometry import vec_type
from .params import ParameterError, Parameters
from .terms.contact import CellContact
from .terms.gel import CellGel
from .terms.substrate import Substrate


@dataclass(frozen=True)
class Evaluation:
    """``energy`` (..., n) [pN·µm], ``force`` (..., n, 3) [pN], ``moment`` (..., n, 3) [pN·µm]
    on each cell (for pair terms each cell carries half of each pair energy)."""

    energy: np.ndarray
    force: np.ndarray
    moment: np.ndarray


def _setup(precision: str, device):
    if precision not in ("float32", "float64"):
        raise ParameterError(f"precision = {precision!r} is not allowed: expected 'float32' or 'float64'")
    real = wp.float64 if precision == "float64" else wp.float32
    return real, vec_type(real), np.float64 if precision == "float64" else np.float32, wp.get_device(device)


def _as3(name, a, shape):
    a = np.asarray(a, dtype=np.float64)
    if a.shape != shape:
        raise ParameterError(f"{name}: shape {a.shape} is not allowed: expected {shape}")
    return a


def evaluate_cell_contact(centres, directors, lengths, params: Parameters | None = None, *,
                          device="cpu", precision: str = "float64") -> Evaluation:
    """Cell–cell Hertz contact (eqs. 1–2) among the cells of each configuration.

    ``centres``, ``directors``: (n, 3) or (B, n, 3) [µm]; ``lengths``: (n,) or (B, n) [µm].
    """
    p = params or Parameters()
    real, vec, npr, dev = _setup(precision, device)
    x = np.asarray(centres, dtype=np.float64)
    single = x.ndim == 2
    x = np.atleast_3d(x) if not single else x[None]
    b, n = x.shape[0], x.shape[1]
    d = _as3("directors", np.asarray(directors, dtype=np.float64).reshape(x.shape), x.shape)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    ln = np.broadcast_to(np.asarray(lengths, dtype=np.float64).reshape((b, n) if np.size(lengths) == b * n else (-1,)), (b, n))
    xa = wp.array(x.astype(npr), dtype=vec, device=dev)
    da = wp.array(d.astype(npr), dtype=vec, device=dev)
    la = wp.array(np.ascontiguousarray(ln, dtype=npr), dtype=real, device=dev)
    e = wp.zeros((b, n), dtype=real, device=dev)
    f = wp.zeros((b, n), dtype=vec, device=dev)
    m = wp.zeros((b, n), dtype=vec, device=dev)
    CellContact.evaluate(p, real, dev, xa, da, la, e, f, m)
    out = [a.numpy().astype(np.float64) for a in (e, f, m)]
    if single:
        out = [o[0] for o in out]
    return Evaluation(*out)


def evaluate_substrate(centres, directors, lengths, *, part: str = "elastic", velocities=None,
                       angular_velocities=None, params: Parameters | None = None, device="cpu",
                       precision: str = "float64") -> Evaluation:
    """Cell–substrate term ``part`` ('elastic' eqs. 7–9, 'adhesion' 10–12, 'friction' 15–16)
    for each cell independently. Arrays (..., 3) and (...,); friction needs ``velocities``
    [µm/s] and ``angular_velocities`` [1/s] (zero if omitted) and has zero energy."""
    if part not in Substrate.PARTS:
        raise ParameterError(f"part = {part!r} is not allowed: expected one of {', '.join(Substrate.PARTS)}")
    p = params or Parameters()
    real, vec, npr, dev = _setup(precision, device)
    x = np.asarray(centres, dtype=np.float64)
    lead = x.shape[:-1]
    x = x.reshape(-1, 3)
    nn = np.asarray(directors, dtype=np.float64).reshape(-1, 3)
    nn = nn / np.linalg.norm(nn, axis=-1, keepdims=True)
    ln = np.broadcast_to(np.asarray(lengths, dtype=np.float64), lead).reshape(-1)
    u = np.zeros_like(x) if velocities is None else np.asarray(velocities, dtype=np.float64).reshape(-1, 3)
    w = np.zeros_like(x) if angular_velocities is None else np.asarray(angular_velocities, dtype=np.float64).reshape(-1, 3)
    arrs = [wp.array(a.astype(npr), dtype=vec, device=dev) for a in (x, nn)]
    la = wp.array(ln.astype(npr), dtype=real, device=dev)
    ua, wa = (wp.array(a.astype(npr), dtype=vec, device=dev) for a in (u, w))
    e = wp.zeros(x.shape[0], dtype=real, device=dev)
    f = wp.zeros(x.shape[0], dtype=vec, device=dev)
    m = wp.zeros(x.shape[0], dtype=vec, device=dev)
    Substrate.evaluate(p, real, dev, part, arrs[0], arrs[1], la, ua, wa, e, f, m)
    return Evaluation(e.numpy().astype(np.float64).reshape(lead), f.numpy().astype(np.float64).reshape(lead + (3,)),
                      m.numpy().astype(np.float64).reshape(lead + (3,)))


@dataclass(frozen=True)
class CellGelEvaluation(Evaluation):
    """``Evaluation`` of the cells plus ``gel_force`` (..., m, 3) [pN] on each gel particle.
    Each pair's energy is the cell's (as in the simulation)."""

    gel_force: np.ndarray


def evaluate_cell_gel(centres, directors, lengths, gel_positions, params: Parameters | None = None, *,
                      adhesion: bool = True, device="cpu", precision: str = "float64") -> CellGelEvaluation:
    """Cell–gel contact (docs/model.md §4, eqs. 3–6) between every cell and every gel particle
    of each configuration: Hertz with R_eq = 2R_gel R/(R + R_gel) and the hard core, plus the
    JKR-type adhesion π a² γ_cg when ``adhesion`` (the ``cell_gel_adhesion`` effect). The gel
    network itself is not included.

    ``centres``, ``directors``: (n, 3) or (B, n, 3) [µm]; ``lengths``: (n,) or (B, n) [µm];
    ``gel_positions``: (m, 3) or (B, m, 3) [µm]. Same ``@wp.func`` as the simulation, on any
    Warp device, in float32 or float64.

    Example — a cell along x and one gel particle above its centre, pressed in by δ = 0.1 µm
    (R + R_gel = 1.8 µm): Hertz 5/2 E₀R_eq^½δ^{3/2} = 22.36 pN (R_eq = 0.889 µm), less the
    adhesion πγ_cg R_eq δ = 13.96 pN:

    >>> import warpfilm as wf
    >>> ev = wf.evaluate_cell_gel([[0, 0, 0]], [[1, 0, 0]], [2.0], [[0, 0, 1.7]])
    >>> print(f"force on the particle {ev.gel_force[0][2]:.2f} pN, on the cell {ev.force[0][2]:.2f} pN")
    force on the particle 8.40 pN, on the cell -8.40 pN
    >>> ev = wf.evaluate_cell_gel([[0, 0, 0]], [[1, 0, 0]], [2.0], [[0, 0, 1.7]], adhesion=False)
    >>> print(f"without adhesion {ev.gel_force[0][2]:.2f} pN, energy {ev.energy[0]:.3f} pN um")
    without adhesion 22.36 pN, energy 0.894 pN um
    """
    p = params or Parameters()
    real, vec, npr, dev = _setup(precision, device)
    x = np.asarray(centres, dtype=np.float64)
    single = x.ndim == 2
    x = x[None] if single else x
    if x.ndim != 3 or x.shape[-1] != 3:
        raise ParameterError(f"centres: shape {np.shape(centres)} is not allowed: expected (n, 3) or (B, n, 3)")
    b, n = x.shape[0], x.shape[1]
    d = _as3("directors", np.asarray(directors, dtype=np.float64).reshape(x.shape), x.shape)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    ln = np.broadcast_to(np.asarray(lengths, dtype=np.float64).reshape((b, n) if np.size(lengths) == b * n else (-1,)),
                         (b, n))
    g = np.asarray(gel_positions, dtype=np.float64)
    g = g[None] if g.ndim == 2 else g
    if g.ndim != 3 or g.shape[0] != b or g.shape[-1] != 3:
        raise ParameterError(f"gel_positions: shape {np.shape(gel_positions)} is not allowed: expected (m, 3) or "
                             f"({b}, m, 3)")
    mg = g.shape[1]
    xa = wp.array(x.astype(npr), dtype=vec, device=dev)
    da = wp.array(d.astype(npr), dtype=vec, device=dev)
    la = wp.array(np.ascontiguousarray(ln, dtype=npr), dtype=real, device=dev)
    ga = wp.array(g.astype(npr), dtype=vec, device=dev)
    e = wp.zeros((b, n), dtype=real, device=dev)
    f = wp.zeros((b, n), dtype=vec, device=dev)
    m = wp.zeros((b, n), dtype=vec, device=dev)
    fg = wp.zeros((b, mg), dtype=vec, device=dev)
    CellGel.evaluate(p, real, dev, ("cell_gel_adhesion",) if adhesion else (), xa, da, la, ga, e, f, m, fg)
    out = [a.numpy().astype(np.float64) for a in (e, f, m, fg)]
    if single:
        out = [o[0] for o in out]
    return CellGelEvaluation(*out)
