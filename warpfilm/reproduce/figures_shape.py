"""The figures and printed numbers of claims 1 (growth phases) and 2 (dome to lens) (docs/reproduction.md; dispatched by
``warpfilm.reproduce.figures``)."""
from __future__ import annotations

import json

import numpy as np

from .common import (
    GLASS_JSON,
    MEDIUM,
    MEDIUM_LABEL,
    PHASES,
    REF_VARIANT,
    _plt,
    band,
    errorbar,
    fmt,
    frames_of,
    last_frame,
    save,
    section,
    time_label,
    welch,
)


def claim1(W, out, files):
    """G-II growth: vertical and on-glass fraction against N (per seed), glass reference; the
    paper-size runs (adhesion-onoff's reference variant) and the CPU-size 1 kPa runs."""
    sources = []
    if "adhesion-onoff" in W:
        idx = W["adhesion-onoff"].select(variant=REF_VARIANT)
        if len(idx):
            sources.append((W["adhesion-onoff"], idx, "G-II in gel (graded, paper size)"))
        else:
            print(f"  adhesion-onoff: no finished point of variant {REF_VARIANT!r}")
    if MEDIUM in W:
        ws = W[MEDIUM]
        idx = [i for i in range(len(ws)) if np.isclose(ws.f("gel.modulus")[i], 1000.0)]
        if idx:
            sources.append((ws, idx, MEDIUM_LABEL + ", 1 kPa"))
    if not sources:
        return
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
    glass = json.loads(GLASS_JSON.read_text()) if GLASS_JSON.is_file() else None
    if glass:
        for k, r in enumerate(glass["runs"]):
            N = [row["N"] for row in r["rows"]]
            axs[0].plot(N, [row["vertical"] for row in r["rows"]], color="0.6", lw=0.8, ls="--",
                        label="glass, no gel (CPU, 4 seeds)" if k == 0 else None)
            axs[1].plot(N, [row["on_glass"] for row in r["rows"]], color="0.6", lw=0.8, ls="--",
                        label="glass, no gel (CPU, 4 seeds)" if k == 0 else None)
    for colour, (ws, idx, label) in enumerate(sources):
        first, low = [], []
        for k, (rid, rows) in enumerate(ws.runs(idx).items()):
            N, vf, og = ws.f("count", rows), ws.f("vertical_fraction", rows), ws.f("on_glass_fraction", rows)
            axs[0].plot(N, vf, marker=".", label=label if k == 0 else None, color=f"C{colour}")
            axs[1].plot(N, og, marker=".", label=label if k == 0 else None, color=f"C{colour}")
            hit = np.flatnonzero(vf > 0)
            first.append(N[hit[0]] if len(hit) else np.nan)
            m = N <= 100
            low.append(np.nanmin(og[m]) if m.any() else np.nan)
        print(f"  {label}: N at the first frame with a vertical cell: {fmt(first)}; fewest on the glass at "
              f"N <= 100: {fmt(low)}")
    for ax, lab in zip(axs, ("vertical fraction (|n_z| > 0.8)", "fraction touching the glass")):
        for b in PHASES:
            ax.axvline(b, color="k", lw=0.6, ls=":")
        ax.set(xscale="log", xlabel="cells N", ylabel=lab)
        ax.legend(fontsize=7)
    fig.suptitle("claim 1: G-II growth phases, one line per seed (dotted: experimental phase boundaries)", fontsize=9)
    save(fig, out, "repro_claim1_g2_phases.png", files)
    for ws, idx, label in sources:
        _threshold_pressure(ws, idx, label)


def _threshold_pressure(ws, idx, label):
    """The bottom layer's in-plane pressure at the last frame before the first vertical cell."""
    p_par = []
    for rid in ws.runs(idx):
        frs = frames_of(ws, rid)
        prev = None
        for fr in frs:
            c = fr.cells
            if len(c["position"]) and np.any(np.abs(c["director"][:, 2]) > 0.8):
                break
            prev = fr
        if prev is not None and "stress" in prev.cells and len(prev.cells["position"]):
            c = prev.cells
            low_pt = c["position"][:, 2] - 0.5 * c["length"] * np.abs(c["director"][:, 2]) - c["radius"]
            on = low_pt <= 0.1
            s = np.asarray(c["stress"], dtype=float)
            if on.any():
                p_par.append(float(np.mean(-(s[on, 0, 0] + s[on, 1, 1]) / 2)))
    if p_par:
        print(f"  {label}: bottom-layer in-plane pressure p_par at the frame before the first vertical cell "
              f"[Pa]: {fmt(p_par)}")


def claim2(W, out, files):
    """Contact angle against gel modulus (per Σ₀), and x–z cross-sections at ~10² and ~10⁴ Pa."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.6, 4))
    sections = None
    ws = W.get("substrate-adhesion-dome-lens")
    if ws is not None and len(ws):
        last = ws.last()
        sig, mod, ang = ws.f("substrate.adhesion"), ws.f("gel.modulus"), ws.f("contact_angle_deg")
        for s0 in ws.values("substrate.adhesion"):
            ii = [i for i in last if np.isclose(sig[i], float(s0))]
            mods = sorted({mod[i] for i in ii})
            groups = [[ang[i] for i in ii if np.isclose(mod[i], m)] for m in mods]
            errorbar(ax, mods, groups, f"Σ₀ = {float(s0):g} pN/µm (graded)")
            print(f"  Σ₀ = {float(s0):g} pN/µm, contact angle [deg] at {time_label(ws, ii)}: "
                  + "; ".join(f"{m:g} Pa: {fmt(g)}" for m, g in zip(mods, groups)))
        sections = (ws, [i for i in last if np.isclose(sig[i], 150.0)])
    ws2 = W.get("gel-modulus")
    if ws2 is not None and len(ws2):
        last = ws2.last()
        mod, ang = ws2.f("gel.modulus"), ws2.f("contact_angle_deg")
        mods = sorted({mod[i] for i in last})
        groups = [[ang[i] for i in last if np.isclose(mod[i], m)] for m in mods]
        errorbar(ax, mods, groups, "gel-modulus (uniform gel, Σ₀ = 150)", ls="--")
        print("  gel-modulus, contact angle [deg] at the last frame: "
              + "; ".join(f"{m:g} Pa: {fmt(g)}" for m, g in zip(mods, groups)))
        if sections is None or not sections[1]:
            sections = (ws2, list(last))
    for name, label, ls, suffix in (("repro-claim2-paper", "G-II in gel (graded, paper size, 12 h)", "-", "_paper"),
                                    (MEDIUM, MEDIUM_LABEL, ":", "")):
        ws3 = W.get(name)
        if ws3 is None or not len(ws3):
            continue
        last = ws3.last()
        mod = ws3.f("gel.modulus")
        mods = sorted({mod[i] for i in last})
        angle_cols = [c for c in ws3.tab if str(c).startswith("contact_angle")]  # the default estimator, then others
        for col, what in ([(c, f"contact angle [deg] ({c})") for c in angle_cols]
                          + [("height_um", "height [µm]"), ("radius_um", "base radius [µm]"),
                             ("aspect_ratio", "aspect ratio h/r"), ("count", "cells"),
                             ("vertical_fraction", "vertical fraction"), ("on_glass_fraction", "on-glass fraction")]):
            v = ws3.f(col)
            groups = [[v[i] for i in last if np.isclose(mod[i], m)] for m in mods]
            if col == "contact_angle_deg":
                errorbar(ax, mods, groups, label + ", Σ₀ = 150, tangent (the default)", ls=ls)
                what = "contact angle [deg]"
            print(f"  {name}, {what} at {time_label(ws3, last)}: "
                  + "; ".join(f"{m:g} Pa: {fmt(g)}" for m, g in zip(mods, groups)))
        est = _angle_estimators(ws3, last)
        for col, vals in est.items():
            groups = [[v for v, i in zip(vals, last) if np.isclose(mod[i], m) and np.isfinite(v)] for m in mods]
            print(f"  {name}, contact angle [deg] by {col} (from the run files) at {time_label(ws3, last)}: "
                  + "; ".join(f"{m:g} Pa: {fmt(g)}" for m, g in zip(mods, groups)))
            if col == "cap_centres" and any(groups):
                errorbar(ax, mods, groups, label + ", Σ₀ = 150, cap from the centres", ls=ls, marker="s", alpha=0.6)
                _stiff_minus_soft(ws3, last, mods, name, vals, " (cap from the centres)")
        _stiff_minus_soft(ws3, last, mods, name)
        if sections is None or not sections[1]:
            sections = (ws3, list(last))
        _angle_against_time(ws3, out, files, label, suffix)
    ws4 = W.get("dome-lens-sigma-medium")
    if ws4 is not None and len(ws4):
        last = ws4.last()
        sig, mod, ang = ws4.f("substrate.adhesion"), ws4.f("gel.modulus"), ws4.f("contact_angle_deg")
        for k, s0 in enumerate(ws4.values("substrate.adhesion")):
            ii = [i for i in last if np.isclose(sig[i], float(s0))]
            mods = sorted({mod[i] for i in ii})
            # at CPU size the cap from the centres reads these small colonies (docs/analysis.md): drawn
            # when the run files are there, the table's default (tangent) otherwise; both printed
            est = _angle_estimators(ws4, ii)
            if est:
                cap = dict(zip(ii, est["cap_centres"]))
                groups = [[cap[i] for i in ii if np.isclose(mod[i], m) and np.isfinite(cap[i])] for m in mods]
                errorbar(ax, mods, groups, f"{MEDIUM_LABEL}, Σ₀ = {float(s0):g}, cap from the centres", ls=":",
                         marker="sv"[k % 2])
                for col, vals in est.items():
                    by = dict(zip(ii, vals))
                    print(f"  dome-lens-sigma-medium, Σ₀ = {float(s0):g} pN/µm, contact angle [deg] by {col} (from the "
                          f"run files) at {time_label(ws4, ii)}: " + "; ".join(
                              f"{m:g} Pa: {fmt([by[i] for i in ii if np.isclose(mod[i], m) and np.isfinite(by[i])])}"
                              for m in mods))
                _stiff_minus_soft(ws4, ii, mods, f"dome-lens-sigma-medium, Σ₀ = {float(s0):g} pN/µm",
                                  est["cap_centres"], " (cap from the centres)")
            else:
                groups = [[ang[i] for i in ii if np.isclose(mod[i], m)] for m in mods]
                errorbar(ax, mods, groups, f"{MEDIUM_LABEL}, Σ₀ = {float(s0):g}, tangent (the default)", ls=":",
                         marker="sv"[k % 2])
            for col, name in (("contact_angle_deg", "contact angle [deg]"), ("aspect_ratio", "aspect ratio h/r"),
                              ("vertical_fraction", "vertical fraction"), ("on_glass_fraction", "on-glass fraction")):
                v = ws4.f(col)
                print(f"  dome-lens-sigma-medium, Σ₀ = {float(s0):g} pN/µm, {name} at {time_label(ws4, ii)}: "
                      + "; ".join(f"{m:g} Pa: {fmt([v[i] for i in ii if np.isclose(mod[i], m)])}" for m in mods))
            _stiff_minus_soft(ws4, ii, mods, f"dome-lens-sigma-medium, Σ₀ = {float(s0):g} pN/µm")
    ax.set(xscale="log", xlabel="gel modulus [Pa]", ylabel="contact angle [deg]",
           title="claim 2: dome-to-lens, mean ± 95% CI over seeds")
    ax.legend(fontsize=7)
    save(fig, out, "repro_claim2_contact_angle.png", files)
    if sections is None or not sections[1]:
        return
    wsx, ii = sections
    mods = np.array([float(wsx.tab["gel.modulus"][i]) for i in ii])
    picks = []
    for want in (100.0, 1.0e4):
        j = int(np.argmin(np.abs(np.log10(mods) - np.log10(want))))
        fr = last_frame(wsx, wsx.tab["run_id"][ii[j]])
        if fr is not None:
            picks.append((mods[j], wsx.tab["seed"][ii[j]], fr))
    if not picks:
        return
    fig, axs = plt.subplots(1, len(picks), figsize=(6 * len(picks), 2.4), squeeze=False, sharex=True, sharey=True)
    for ax, (m, seed, fr) in zip(axs[0], picks):
        section(ax, fr, f"{m:g} Pa, seed {seed}")
    fig.suptitle("claim 2: cross-sections through the biofilm (cell axes)", fontsize=9)
    save(fig, out, "repro_claim2_sections.png", files)


def _angle_estimators(ws, idx):
    """The three named contact-angle estimators (``warpfilm.analysis.Shape``) of each run's last
    frame, aligned with ``idx`` (NaN where the run file is missing): {"tangent": [...],
    "cap_centres": [...], "tips": [...]} — empty when no run file exists."""
    from warpfilm.analysis import Shape

    out = {"tangent": [], "cap_centres": [], "tips": []}
    found = False
    for i in idx:
        fr = last_frame(ws, ws.tab["run_id"][i])
        if fr is None or not len(fr.cells["position"]):
            for k in out:
                out[k].append(float("nan"))
            continue
        found = True
        sh = Shape(on_substrate=True).compute(fr)
        out["tangent"].append(float(sh.contact_angle_tangent))
        out["cap_centres"].append(float(sh.contact_angle_cap))
        out["tips"].append(float(sh.contact_angle_tips))
    return out if found else {}



def _stiff_minus_soft(ws, rows, mods, label, angles=None, what=""):
    """The stiffest gel's contact angle minus each softer one's (Welch 95%), over the rows ``rows``
    (``angles``: values aligned with ``rows`` instead of the table's default estimator, named
    ``what``; NaN left out)."""
    mod = ws.f("gel.modulus")
    ang = dict(zip(rows, angles)) if angles is not None else {i: ws.f("contact_angle_deg")[i] for i in rows}
    hi = max(mods)

    def at(m):
        return [ang[i] for i in rows if np.isclose(mod[i], m) and np.isfinite(ang[i])]
    print(f"  {label}, contact angle{what} {hi:g} Pa − softer (Welch 95%): "
          + "; ".join(f"− {m:g} Pa: {welch(at(hi), at(m))}" for m in mods if m != hi))


def _angle_against_time(ws, out, files, label=MEDIUM_LABEL, suffix=""):
    """The CPU-size study's contact angle and height against time, one band (mean ± 95% CI over
    seeds) per gel modulus: where the stiff gel's early cap (cells pushed off the glass, the
    smoke test's reading) turns into the flat lens."""
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.6))
    mod = ws.f("gel.modulus")
    for m in sorted({float(v) for v in mod if np.isfinite(v)}):
        idx = [i for i in range(len(ws)) if np.isclose(mod[i], m)]
        for ax, col in zip(axs, ("contact_angle_deg", "height_um")):
            band(ax, ws, idx, ws.f("time_h"), col, f"{m:g} Pa")
    for ax, lab in zip(axs, ("contact angle [deg]", "height [µm]")):
        ax.set(xlabel="time [h]", ylabel=lab)
        ax.legend(fontsize=7)
    fig.suptitle(f"claim 2 ({ws.name}: {label}), mean ± 95% CI over seeds", fontsize=9)
    save(fig, out, f"repro_claim2_angle_time{suffix}.png", files)
