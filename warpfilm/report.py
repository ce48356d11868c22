"""``warpfilm analyze RUN.h5 -o DIR``: time series, profiles and maps as CSV/HDF5, and figures.

Files: ``timeseries.csv`` (one row per frame, ``TimeSeries.COLUMNS``), ``profiles.csv``
(radial profiles of p and τ_eq of the last frame, 1 µm bins), ``maps.h5`` (r–z maps of S, p,
τ_eq, alignment, density, rotation speed with their bin edges), and the figures
``count_order.png``, ``radial_stress.png``, ``rz_maps.png``, ``bipolar.png``, ``contact_angle.png``, and
for lateral-compression runs ``compression.png`` (mean τ_eq and alignment against (t − t₀)/T_double,
docs/model.md §12).

Small colonies: S, S_b, the boundary layer, aspect ratio, contact angle and vertical fraction
mean little below ``analysis.MIN_CELLS`` cells (S of 2 cells is 1, the cap through a few flat
cells gives any angle). Such frames are marked in ``timeseries.csv`` (column ``small_n``) and
drawn as open symbols, and ``analyze`` warns once naming the quantities, frames and counts.
"""
from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np

from .analysis import MIN_CELLS, Fields, Nematic, StressInvariants, TimeSeries, _axis_coords, bin_rz


class AnalysisWarning(UserWarning):
    """A result computed from too few cells to mean much (the CLI prints it as one line)."""


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def analyze(run, outdir) -> list[Path]:
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    on_sub = "substrate" in run.effects
    frames = run.frames
    if not frames:
        from .params import ParameterError

        raise ParameterError(f"{run.path}: holds no complete frame yet")
    tso = TimeSeries(on_substrate=on_sub).compute(run)
    ts, small = tso.data, tso.small_n
    nmin = min(MIN_CELLS.values())
    if small.any():
        k = np.flatnonzero(small)
        cnt = ts["count"][k]
        which = "all frames" if small.all() else f"frames {k[0]}..{k[-1]} (t <= {ts['time_h'][k[-1]]:.2f} h)"
        warnings.warn(f"{run.path}: {which} have fewer than {nmin} cells ({int(cnt.min())}..{int(cnt.max())}): "
                      f"their S, aspect ratio, contact angle and vertical fraction describe a few cells, not a "
                      f"biofilm (small_n in timeseries.csv, open symbols in the figures)", AnalysisWarning, stacklevel=2)
    out = []
    p = outdir / "timeseries.csv"
    with open(p, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TimeSeries.COLUMNS + ("small_n",))
        for k in range(len(ts["time_h"])):
            w.writerow([f"{ts[c][k]:.6g}" for c in TimeSeries.COLUMNS] + [int(small[k])])
    out.append(p)
    last = frames[-1]
    c = last.cells
    nm = Nematic(on_substrate=on_sub).compute(last)
    fl = Fields(on_substrate=on_sub).compute(last)
    r, _, z, _ = _axis_coords(c["position"], on_sub)
    maps = {"S": nm.order_rz, "density_per_um3": fl.density, "rotation_speed_rad_per_h": fl.rotation_speed}
    stress = "stress" in c
    if stress:
        si = StressInvariants().compute(last)
        for name, v in (("pressure_Pa", si.pressure), ("tau_eq_Pa", si.tau_eq), ("alignment", si.alignment)):
            maps[name] = bin_rz(r, z, v)[2]
        edges = np.arange(0.0, r.max() + 1.0 + 1e-9, 1.0)
        ir = np.clip(np.digitize(r, edges) - 1, 0, len(edges) - 2)
        cnt = np.bincount(ir, minlength=len(edges) - 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            prof_p = np.bincount(ir, si.pressure, len(edges) - 1) / cnt
            prof_t = np.bincount(ir, si.tau_eq, len(edges) - 1) / cnt
        p = outdir / "profiles.csv"
        with open(p, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["r_um", "cells", "pressure_Pa", "tau_eq_Pa"])
            for k in range(len(cnt)):
                w.writerow([f"{0.5 * (edges[k] + edges[k + 1]):.3g}", int(cnt[k]), f"{prof_p[k]:.6g}", f"{prof_t[k]:.6g}"])
        out.append(p)
    import h5py

    p = outdir / "maps.h5"
    with h5py.File(p, "w") as f:
        f.attrs["time_s"] = last.time
        f.create_dataset("r_edges_um", data=nm.r_edges)
        f.create_dataset("z_edges_um", data=nm.z_edges)
        for k, v in maps.items():
            f.create_dataset(k, data=v)
    out.append(p)
    plt = _plt()
    t = ts["time_h"]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    ax[0].semilogy(t, ts["count"], "o-")
    ax[0].set(xlabel="t [h]", ylabel="cells", title="cell count")
    _flagged(ax[1], t, ts["S"], small, "o-", label="S (whole biofilm)")
    _flagged(ax[1], t, ts["vertical_fraction"], small, "s--", label="vertical fraction")
    ax[1].set(xlabel="t [h]", ylabel="order", ylim=(0, 1), title="nematic order")
    ax[1].legend()
    out.append(_save(fig, outdir / "count_order.png"))
    if stress:
        fig, ax = plt.subplots(figsize=(5, 3.6))
        rc = 0.5 * (edges[1:] + edges[:-1])
        ax.plot(rc, prof_p, "o-", label="pressure p")
        ax.plot(rc, prof_t, "s-", label="τ_vm = √(3J₂)")
        ax.set(xlabel="r [µm]", ylabel="stress [Pa]", title=f"radial profiles, t = {last.time / 3600:.1f} h")
        ax.legend()
        out.append(_save(fig, outdir / "radial_stress.png"))
    names = [("S", "S", "viridis", (0, 1))]
    if stress:
        names += [("pressure_Pa", "p [Pa]", "magma", None), ("tau_eq_Pa", "τ_vm = √(3J₂) [Pa]", "magma", None),
                  ("alignment", "|n̂₁·n̂_c|", "coolwarm", (0, 1))]
    names += [("density_per_um3", "density [1/µm³]", "cividis", None)]
    fig, axs = plt.subplots(1, len(names), figsize=(3.3 * len(names), 3.4), squeeze=False)
    ext = [nm.r_edges[0], nm.r_edges[-1], nm.z_edges[0], nm.z_edges[-1]]
    for a, (k, label, cmap, clim) in zip(axs[0], names):
        im = a.imshow(maps[k].T, origin="lower", extent=ext, aspect="equal", cmap=cmap,
                      vmin=None if clim is None else clim[0], vmax=None if clim is None else clim[1])
        a.set(xlabel="r [µm]", ylabel="z [µm]", title=label)
        fig.colorbar(im, ax=a, shrink=0.8)
    fig.suptitle(f"r–z maps, t = {last.time / 3600:.1f} h, {last.count} cells"
                 + (f" (fewer than {nmin}: a few cells, not a biofilm)" if last.count < nmin else ""))
    out.append(_save(fig, outdir / "rz_maps.png"))
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    ax[0].plot(t, ts["S_b"], "o-")
    ax[0].set(xlabel="t [h]", ylabel="S_b", title="bipolar order (outer 3 layers)")
    ax[1].plot(t, ts["boundary_layer_um"], "o-")
    ax[1].set(xlabel="t [h]", ylabel="thickness [µm]", title="bipolar boundary layer")
    out.append(_save(fig, outdir / "bipolar.png"))
    fig, ax = plt.subplots(figsize=(5, 3.6))
    _flagged(ax, t, ts["contact_angle_deg"], small, "o-")
    ax.set(xlabel="t [h]", ylabel="contact angle [deg]", title="contact angle at the substrate")
    if small.any():
        ax.text(0.02, 0.02, f"open symbols: fewer than {nmin} cells", transform=ax.transAxes, fontsize=8)
    out.append(_save(fig, outdir / "contact_angle.png"))
    if stress and "lateral_compression" in run.effects:
        prm = run.parameters
        t0, td = prm["compression"]["start"], prm["cell"]["doubling_time"]
        x = (ts["time_h"] * 3600.0 - t0) / td
        fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
        ax[0].plot(x, ts["mean_tau_eq_Pa"], "o-")
        ax[0].set(xlabel="(t − t₀) / T_double", ylabel="mean τ_vm = √(3J₂) [Pa]", title="von Mises equivalent stress")
        ax[1].plot(x, ts["mean_alignment"], "o-")
        ax[1].set(xlabel="(t − t₀) / T_double", ylabel="mean |n̂₁·n̂_c|", title="stress–director alignment")
        for a in ax:
            a.axvline(0.0, color="grey", ls=":")
            a.axvspan(0.0, prm["compression"]["ramp"] / td, color="grey", alpha=0.15)
        out.append(_save(fig, outdir / "compression.png"))
    return out


def _flagged(ax, t, y, small, fmt, **kw):
    """A line with filled symbols where the colony is large enough and open ones where it is not."""
    (line,) = ax.plot(t, y, fmt, **kw)
    if small.any():
        line.set_markevery(list(np.flatnonzero(~small)))
        ax.plot(t[small], y[small], fmt[0], mfc="none", color=line.get_color())


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path
