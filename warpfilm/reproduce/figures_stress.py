"""The figures and printed numbers of claims 3 (stress profiles), 4 (boundary shear), 5 (bipolar layer) and 6 (stress directions) (docs/reproduction.md; dispatched by
``warpfilm.reproduce.figures``)."""
from __future__ import annotations

import numpy as np

from .common import (
    MEDIUM,
    REF_VARIANT,
    SIZES,
    _plt,
    band,
    errorbar,
    fmt,
    last_frame,
    save,
    time_label,
    welch,
)


def _shells(ws, idx, on_substrate):
    """``StressShells`` (issue 37: normal depth below the local interface, 1 µm shells, the shell's
    mean stress tensor and the mean of per-cell invariants) of each run's last frame with stress
    and ≥ 20 cells; and the runs' radii [µm]."""
    from warpfilm.interface import LocalInterface
    from warpfilm.profiles import StressShells

    shells, radii = [], []
    for rid in ws.runs(idx):
        fr = last_frame(ws, rid)
        if fr is None or "stress" not in fr.cells or len(fr.cells["position"]) < 20:
            continue
        shells.append(StressShells(LocalInterface(on_substrate=on_substrate), n_boot=0).compute(fr))
        pos = np.asarray(fr.cells["position"], float)
        radii.append(float(np.max(np.hypot(pos[:, 0] - pos[:, 0].mean(), pos[:, 1] - pos[:, 1].mean()))))
    return shells, radii


def _shell_groups(shells, series, column, min_count=3):
    """Per shell, the runs' values of ``column`` in ``series`` (shells of < ``min_count`` cells
    left out): (centres [µm], [[values of shell k over runs] ...])."""
    acc = {}
    for sh in shells:
        d = sh.series.get(series)
        if d is None:
            continue
        for k, (v, n) in enumerate(zip(d[column], d["count"])):
            if n >= min_count and np.isfinite(v):
                acc.setdefault(k, []).append(float(v))
    ks = sorted(acc)
    dl = shells[0].dl if shells else 1.0
    return np.array([(k + 0.5) * dl for k in ks]), [acc[k] for k in ks]


# what claims 3 and 4 read from StressShells: (column, label); τ is von Mises √(3J₂) (the project's τ_eq)
SHELL_COLS = (("tensor_pressure_Pa", "p [Pa]"), ("tensor_tau_vm_Pa", "τ_vm = √(3J₂) [Pa]"))


def claim3(W, out, files):
    """p and τ against the normal depth below the local interface, G-I and G-II (issue 37): the
    invariants of each 1 µm shell's mean stress tensor; G-II also without the glass-touching cells
    (``above_glass``); the mean of per-cell invariants printed beside them."""
    plt = _plt()
    cases = []
    if "adhesion" in W:
        cases.append(("G-I (adhesion study, Γ = 50)", W["adhesion"], W["adhesion"].select(**{"gel.cell_adhesion": 50.0}),
                      False))
    if "adhesion-onoff" in W:
        cases.append((f"G-II (adhesion-onoff, {REF_VARIANT})", W["adhesion-onoff"],
                      W["adhesion-onoff"].select(variant=REF_VARIANT), True))
    if "adhesion-medium" in W:  # CPU size, fast preset: the profile's shape only
        ws = W["adhesion-medium"]
        cases.append(("G-I CPU size (adhesion-medium, Γ = 50, fast preset: magnitudes biased)", ws,
                      [i for i in ws.last() if np.isclose(ws.f("gel.cell_adhesion")[i], 50.0)], False))
    if MEDIUM in W:  # the fast preset's stresses are ~+90 % in gel (docs/numerics.md §Presets): the shape only
        ws = W[MEDIUM]
        cases.append((f"G-II CPU size ({MEDIUM}, 1 kPa, fast preset: magnitudes biased)", ws,
                      [i for i in ws.last() if np.isclose(ws.f("gel.modulus")[i], 1000.0)], True))
    cases = [c for c in cases if len(c[2])]
    if not cases:
        print("  no finished reference points")
        return
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
    drew = False
    for lab, ws, idx, sub in cases:
        shells, radii = _shells(ws, idx, sub)
        for series in (("all", "above_glass") if sub else ("all",)):
            tag = "" if series == "all" else ", above the glass layer"
            for ax, (col, _) in zip(axs, SHELL_COLS):
                x, groups = _shell_groups(shells, series, col)
                if len(x):
                    errorbar(ax, x, groups, f"{lab}{tag}, R ≈ {np.mean(radii):.0f} µm",
                             ls="-" if series == "all" else "--")
                    drew = True
            for col, _ in SHELL_COLS + (("cell_pressure_Pa", ""), ("cell_tau_vm_Pa", "")):
                x, groups = _shell_groups(shells, series, col)
                if len(x):
                    print(f"  {lab}{tag}: {col} by normal depth: "
                          + "; ".join(f"{xx:g} µm: {fmt(g)}" for xx, g in list(zip(x, groups))[:8])
                          + (" …" if len(x) > 8 else ""))
        if sub:
            x, groups = _shell_groups(shells, "glass", "tensor_tau_vm_Pa")
            if len(x):
                print(f"  {lab}, the glass layer alone: tensor_tau_vm_Pa by normal depth: "
                      + "; ".join(f"{xx:g} µm: {fmt(g)}" for xx, g in list(zip(x, groups))[:8]))
    if MEDIUM in W:  # the other moduli of the CPU-size study: printed, not drawn
        ws = W[MEDIUM]
        for m in (100.0, 1.0e4):
            idx = [i for i in ws.last() if np.isclose(ws.f("gel.modulus")[i], m)]
            shells, _ = _shells(ws, idx, True) if idx else ([], [])
            for col, _ in SHELL_COLS:
                x, groups = _shell_groups(shells, "above_glass", col)
                if len(x):
                    print(f"  G-II CPU size ({MEDIUM}, {m:g} Pa), above the glass layer: {col} by normal depth: "
                          + "; ".join(f"{xx:g} µm: {fmt(g)}" for xx, g in list(zip(x, groups))[:8]))
    if not drew:
        print("  no run files with stress (points' run.h5) to profile")
        _plt().close(fig)
        return
    for ax, (_, q) in zip(axs, SHELL_COLS):
        ax.set(xlabel="normal depth below the local interface d [µm]", ylabel=f"shell's mean stress: {q}")
    handles, labels = axs[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=1, fontsize=7, frameon=False)
    fig.suptitle("claim 3: stress profiles at the last frame: invariants of each 1 µm shell's mean stress tensor "
                 "(docs/analysis.md), mean ± 95% CI over seeds", fontsize=9)
    fig.tight_layout(rect=(0, 0.07 * len(labels), 1, 1))
    save(fig, out, "repro_claim3_stress_profiles.png", files)


def claim4(W, out, files):
    """Boundary τ_eq (outermost 1 µm shell) and mean τ_eq over time, with and without adhesion
    (paper size and the CPU-size adhesion-onoff-medium)."""
    for name, suffix, what in SIZES["adhesion-onoff"]:
        if name in W:
            _claim4(W[name], out, files, suffix, what)


def _claim4(ws, out, files, suffix, what):
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
    variants = ws.values("variant")
    bound, bound_above, bound_cell = {}, {}, {}
    for v in variants:
        idx = ws.select(variant=v)
        band(axs[1], ws, idx, ws.f("time_h"), "mean_tau_eq_Pa", v)
        shells, _ = _shells(ws, idx, True)

        def first(series, col):
            vals = []
            for sh in shells:
                d = sh.series.get(series)
                if d is not None and len(d["count"]) and d["count"][0] >= 3 and np.isfinite(d[col][0]):
                    vals.append(float(d[col][0]))
            return vals
        bound[v] = first("all", "tensor_tau_vm_Pa")
        bound_above[v] = first("above_glass", "tensor_tau_vm_Pa")
        bound_cell[v] = first("all", "cell_tau_vm_Pa")
    if any(bound.values()):
        x = np.arange(len(variants))
        errorbar(axs[0], x, [bound[v] for v in variants], "outermost shell, all cells")
        errorbar(axs[0], x + 0.1, [bound_above[v] for v in variants], "outermost shell, above the glass layer")
        axs[0].set_xticks(x, variants)
        axs[0].legend(fontsize=7)
    axs[0].set(ylabel="boundary τ_vm = √(3J₂) [Pa] (shell's mean tensor, d < 1 µm)", xlabel="cell–gel adhesion")
    axs[1].set(xlabel="t [h]", ylabel="mean per-cell τ_eq = √(3J₂) [Pa]")
    axs[1].legend(fontsize=7)
    fig.suptitle(f"claim 4: shear stress with and without cell–gel adhesion ({what}), mean ± 95% CI over seeds",
                 fontsize=9)
    save(fig, out, f"repro_claim4_boundary_tau{suffix}.png", files)
    last = ws.last()
    mean_tau = {}
    for v in variants:
        ii = [i for i in last if ws.tab["variant"][i] == v]
        mean_tau[v] = ws.f("mean_tau_eq_Pa", ii)
        print(f"  {ws.name} {v}: boundary τ_vm [Pa] (outermost 1 µm shell's mean tensor) all {fmt(bound[v])}, "
              f"above the glass layer {fmt(bound_above[v])}, mean of per-cell τ_vm {fmt(bound_cell[v])}; "
              f"mean per-cell τ_eq at {time_label(ws, ii)} {fmt(mean_tau[v])}")
    if "off" in bound and REF_VARIANT in bound:
        print(f"  {ws.name} off − {REF_VARIANT} (Welch 95%): boundary τ_vm {welch(bound['off'], bound[REF_VARIANT])} Pa, "
              f"above the glass layer {welch(bound_above['off'], bound_above[REF_VARIANT])} Pa, "
              f"mean τ_eq {welch(mean_tau['off'], mean_tau[REF_VARIANT])} Pa")


def claim5(W, out, files):
    """S_b and the boundary layer d against Γ and E₀, d/R over time (G-I; paper size and the
    CPU-size adhesion-medium, shell-modulus-medium)."""
    for (na, ne), suffix, what in ((("adhesion", "shell-modulus"), "", "G-I, paper size"),
                                   (("adhesion-medium", "shell-modulus-medium"), "_medium",
                                    "G-I, source's box, 9 h, fast preset")):
        if na in W or ne in W:
            _claim5(W.get(na), W.get(ne), out, files, suffix, what)


def _claim5(ws, ws_e, out, files, suffix, what):
    plt = _plt()
    fig, axs = plt.subplots(1, 4, figsize=(17, 3.8))
    if ws is not None and len(ws):
        last = ws.last()
        gs = [float(g) for g in ws.values("gel.cell_adhesion")]
        gam = ws.f("gel.cell_adhesion")
        for ax, col, lab in ((axs[0], "S_b", "S_b"), (axs[1], "boundary_layer_um", "d [µm]")):
            y = ws.f(col)
            groups = [[y[i] for i in last if np.isclose(gam[i], g)] for g in gs]
            errorbar(ax, gs, groups, f"{ws.name}, {time_label(ws, last)}")
            ax.set(xlabel="cell–gel adhesion Γ [pN/µm]", ylabel=lab)
            print(f"  {ws.name} {lab} against Γ: " + "; ".join(f"{g:g}: {fmt(x)}" for g, x in zip(gs, groups)))
            if len(gs) >= 2:
                print(f"  {ws.name} {lab} Γ = {gs[-1]:g} − Γ = {gs[0]:g} (Welch 95%): {welch(groups[-1], groups[0])}")
        r = ws.f("radius_um")
        with np.errstate(invalid="ignore", divide="ignore"):
            d_over_r = np.where(r > 0, ws.f("boundary_layer_um") / r, np.nan)
        t = ws.f("time_h")
        for g in gs:
            band(axs[3], ws, ws.select(**{"gel.cell_adhesion": g}), t, d_over_r, f"Γ = {g:g}")
        axs[3].set(xlabel="t [h]", ylabel="d / R (R = radius_um)")
        axs[3].legend(fontsize=7)
    ws = ws_e
    if ws is not None and len(ws):
        last = ws.last()
        es = [float(e) for e in ws.values("cell.shell_modulus")]
        e0 = ws.f("cell.shell_modulus")
        for col, lab in (("boundary_layer_um", "d"), ("S_b", "S_b")):
            y = ws.f(col)
            groups = [[y[i] for i in last if np.isclose(e0[i], e)] for e in es]
            if col == "boundary_layer_um":
                m, _ = errorbar(axs[2], es, groups, f"{ws.name}, {time_label(ws, last)}")
            print(f"  {ws.name} {lab} against E₀: " + "; ".join(f"{e:g} Pa: {fmt(x)}" for e, x in zip(es, groups)))
        axs[2].set(xscale="log", xlabel="shell stiffness E₀ [Pa]", ylabel="d [µm]")
        if len(m) >= 2 and np.isfinite(m[0]) and m[0] > 0:
            print(f"  {ws.name} d(E₀ = {es[-1]:g}) / d(E₀ = {es[0]:g}) = {m[-1] / m[0]:.2f} (ratio of means)")
    for ax in axs[:3]:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle(f"claim 5: bipolar boundary layer ({what}; S_b over the three outer cell layers of the local "
                 "interface; d: the outer run of 0.2 µm shells with S_b ≥ 0.455 + 0.1, docs/analysis.md), "
                 "mean ± 95% CI over seeds", fontsize=9)
    save(fig, out, f"repro_claim5_boundary_layer{suffix}.png", files)


def claim6(W, out, files):
    """Alignment |n̂₁·n̂_c| over time, anisotropy and the bottom layer's stress direction (G-II;
    paper size and the CPU-size adhesion-onoff-medium)."""
    for name, suffix, what in SIZES["adhesion-onoff"]:
        if name in W:
            _claim6(W[name], out, files, suffix, what)


def _claim6(ws, out, files, suffix, what):
    from warpfilm.profiles import StressAnisotropy

    idx = ws.select(variant=REF_VARIANT)
    if not len(idx):
        print(f"  {ws.name}: no finished point of variant {REF_VARIANT!r}")
        return
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
    band(axs[0], ws, idx, ws.f("time_h"), "mean_alignment", "⟨|n̂₁·n̂_c|⟩ (table)")
    axs[0].set(xlabel="t [h]", ylabel="alignment")
    axs[0].legend(fontsize=7)
    al1, alm, an, bz, b1 = [], [], [], [], []
    for rid in ws.runs(idx):
        fr = last_frame(ws, rid)
        if fr is None or "stress" not in fr.cells or not len(fr.cells["position"]):
            continue
        a1 = StressAnisotropy(which="first").compute(fr)
        am = StressAnisotropy(which="magnitude").compute(fr)
        al1.append(a1.mean_alignment)
        alm.append(am.mean_alignment)
        an.append(float(np.mean(am.anisotropy)))
        bz.append(am.bottom_vertical_fraction)
        b1.append(a1.bottom_vertical_fraction)
    # which principal direction the source's "mostly along z" means is not recorded: both shares
    labels = ["|n̂₁·n̂_c|", "|n̂_σ·n̂_c|", "α_σ", "bottom: n̂_σ ∥ z", "bottom: n̂₁ ∥ z"]
    if al1:
        errorbar(axs[1], np.arange(5), [al1, alm, an, bz, b1], "last frame", ls="none")
        axs[1].axhline(1.0 - 1.0 / np.sqrt(2.0), color="0.5", lw=0.8, ls="--")  # random directions within 45° of z
        axs[1].set_xticks(np.arange(5), labels, fontsize=8)
        axs[1].set(ylim=(0, 1), ylabel="mean over cells")
    fig.suptitle(f"claim 6: stress direction and alignment ({what}, {REF_VARIANT}), mean ± 95% CI over seeds",
                 fontsize=9)
    save(fig, out, f"repro_claim6_alignment{suffix}.png", files)
    for lab, v in zip(labels, (al1, alm, an, bz, b1)):
        print(f"  {ws.name} {lab} at the last frame: {fmt(v)}")
    print(f"  (isotropic random directions: ⟨|n̂·n̂_c|⟩ = 0.5, a share {1.0 - 1.0 / np.sqrt(2.0):.3f} within 45° of z)")
