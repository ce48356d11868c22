"""The figures and printed numbers of claims 7 (lateral compression), 8 (patterned gel), 9 (divisions) and 10 (contact law) (docs/reproduction.md; dispatched by
``warpfilm.reproduce.figures``)."""
from __future__ import annotations

import numpy as np

from .common import (
    DIVISION_WINDOW_S,
    SIZES,
    STEP_CHECK_7,
    T_DOUBLE,
    UNSTABLE_DEG,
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


def claim7(W, out, files):
    """τ_eq and alignment against (t − t₀)/T_double per strain (paper size and the CPU-size
    lateral-compression-medium)."""
    for name, suffix, what in SIZES["lateral-compression"]:
        if name in W:
            _claim7(W[name], out, files, suffix, what)
    if STEP_CHECK_7 in W and "lateral-compression-medium" in W:
        _claim7_step_check(W[STEP_CHECK_7], W["lateral-compression-medium"])


def _claim7_step_check(blk, fast):
    """The fast preset against the block 1.8 s step (lateral-compression-medium-block, the seeds
    it has done): per seed the paired 20 % − 0 % difference (a seed's two runs are one until t₀)
    of τ_eq and alignment at each tabulated time, mean ± 95 % over those seeds, both steps."""
    seeds = [float(x) for x in blk.values("seed")]
    rels = (0.1, 0.2, 0.5, 1.0, 2.0, 3.0)

    def paired(ws, col, rel):
        t0, td = _compression_times(ws, np.arange(len(ws)))
        x, y, out = (ws.f("time_h") * 3600.0 - t0) / td, ws.f(col), []
        for seed in seeds:
            v = []
            for s in (0.0, 0.2):
                idx = [i for i in ws.select(**{"compression.strain": s, "seed": seed}) if abs(x[i] - rel) < 0.05]
                v.append(y[idx[0]] if idx else np.nan)
            out.append(v[1] - v[0])
        return out

    for col in ("mean_tau_eq_Pa", "mean_alignment"):
        parts = [f"{rel:+g} T: block {fmt(paired(blk, col, rel))}, fast {fmt(paired(fast, col, rel))}" for rel in rels]
        print(f"  step check (seeds {', '.join(f'{x:g}' for x in seeds)}), 20 % − 0 % paired, {col}: " + "; ".join(parts))


def _claim7(ws, out, files, suffix, what):
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
    t = ws.f("time_h") * 3600.0
    rels = (-0.1, 0.0, 0.2, 0.5, 1.0, 2.0, 3.0)
    at = {}  # (strain, column) → [values at each rel]
    for s in ws.values("compression.strain"):
        idx = ws.select(**{"compression.strain": float(s)})
        t0, td = _compression_times(ws, idx)
        x = lambda i, t0=t0, td=td: (t[i] - t0) / td
        near = idx[(t[idx] >= t0 - 0.2 * td)]
        for ax, col in zip(axs, ("mean_tau_eq_Pa", "mean_alignment")):
            band(ax, ws, near, x, col, f"strain {float(s):g}")
        for col in ("mean_tau_eq_Pa", "mean_alignment"):
            y = ws.f(col)
            parts = []
            for rel in rels:
                sel = [i for i in idx if abs(x(i) - rel) < 0.05]
                at.setdefault((float(s), col), []).append(list(y[sel]))
                parts.append(f"{rel:+g} T: {fmt(y[sel])}")
            print(f"  {ws.name} strain {float(s):g}, {col} at (t − t₀)/T_double " + "; ".join(parts))
    for (s, col), vals in sorted(at.items()):
        ctrl = at.get((0.0, col))
        if s != 0.0 and ctrl is not None:
            print(f"  {ws.name} strain {s:g} − strain 0, {col} (Welch 95%): "
                  + "; ".join(f"{rel:+g} T: {welch(v, c)}" for rel, v, c in zip(rels, vals, ctrl)))
    if at:  # every point of a study shares t₀ and T_double (the last strain's)
        _frames_apart(ws, lambda idx, t0=t0, td=td: (t[np.asarray(idx, dtype=int)] - t0) / td)
    for ax, lab in zip(axs, ("mean τ_eq [Pa]", "⟨|n̂₁·n̂_c|⟩")):
        ax.axvspan(0.0, 0.5, color="0.9", zorder=0)
        ax.set(xlabel="(t − t₀) / T_double", ylabel=lab)
        ax.legend(fontsize=7)
    fig.suptitle(f"claim 7: lateral compression ({what}; ramp shaded), mean ± 95% CI over seeds", fontsize=9)
    save(fig, out, f"repro_claim7_compression{suffix}.png", files)


def _compression_times(ws, idx):
    """t₀ (``compression.start``) and T_double [s] of the points of rows ``idx`` (the scene's
    defaults where the point does not set them)."""
    data = ws.point_data(ws.tab["run_id"][idx[0]]) if len(idx) else {}
    return (float(data.get("compression", {}).get("start", 36000.0)),
            float(data.get("cell", {}).get("doubling_time", T_DOUBLE)))


def _frames_apart(ws, rels_of):
    """Every frame after t₀: how many compressed-minus-control intervals (Welch 95 %) exclude
    zero, per strain and observable, and where (a scan over all frames, not only the tabulated
    times: at 95 % about one in twenty excludes zero by chance)."""
    from warpfilm.study import diff_ci

    for col in ("mean_tau_eq_Pa", "mean_alignment"):
        y = ws.f(col)
        ctrl = ws.select(**{"compression.strain": 0.0})
        rel_ctrl = rels_of(ctrl)
        for s in ws.values("compression.strain"):
            if float(s) == 0.0 or not len(ctrl):
                continue
            idx = ws.select(**{"compression.strain": float(s)})
            rel = rels_of(idx)
            apart = []
            frames = sorted({round(float(r), 1) for r in rel if r > 0.05})
            for fr in frames:
                a = [y[i] for i, r in zip(idx, rel) if abs(r - fr) < 0.05]
                b = [y[i] for i, r in zip(ctrl, rel_ctrl) if abs(r - fr) < 0.05]
                d, h = diff_ci(a, b)
                if np.isfinite(h) and abs(d) > h:
                    apart.append(f"{fr:+g} T {d:+.3g} ± {h:.2g}")
            print(f"  {ws.name} strain {float(s):g} − strain 0, {col}: {len(apart)} of {len(frames)} frames after t₀ "
                  f"exclude zero" + (": " + "; ".join(apart) if apart else ""))


def claim8(W, out, files):
    """Bleb height over the soft cylinder and vertical fraction per gel (paper size and the
    CPU-size patterned-gel-medium)."""
    for name, suffix, what in SIZES["patterned-gel"]:
        if name in W:
            _claim8(W[name], out, files, suffix, what)


def _claim8(ws, out, files, suffix, what):
    from warpfilm.profiles import bleb_height

    plt = _plt()
    variants = ws.values("variant")
    last = ws.last()
    # the soft cylinder's radius, the same footprint for every gel (the uniform ones are the control)
    radii = [float(p.data["gel"]["soft_cylinder_radius"]) for p in ws.spec
             if "patterned_stiffness" in p.data.get("effects", ()) and "soft_cylinder_radius" in p.data.get("gel", {})]
    radius = max(radii) if radii else 20.0
    bleb, vf, vin, h, frames = {}, {}, {}, {}, {}
    for v in variants:
        ii = [i for i in last if ws.tab["variant"][i] == v]
        vf[v] = list(ws.f("vertical_fraction", ii))
        h[v] = list(ws.f("height_um", ii))
        bleb[v], vin[v] = [], []
        for i in ii:
            rid = ws.tab["run_id"][i]
            fr = last_frame(ws, rid)
            if fr is not None and len(fr.cells["position"]):
                frames.setdefault(v, (ws.tab["seed"][i], fr))
                bleb[v].append(bleb_height(fr, axis_xy=(0.0, 0.0), radius=radius))
                c = fr.cells
                over = np.hypot(c["position"][:, 0], c["position"][:, 1]) < radius
                if over.any():  # |n_z| > 0.8, the table's vertical_fraction criterion, over the footprint
                    vin[v].append(float(np.mean(np.abs(c["director"][over, 2]) > 0.8)))
    fig, axs = plt.subplots(1, 4, figsize=(17, 3.8))
    x = np.arange(len(variants))
    for ax, d, lab in ((axs[0], bleb, f"bleb [µm] (top, r < {radius:g} vs {radius:g}–{2 * radius:g} µm)"),
                       (axs[1], vf, "vertical fraction (all cells)"),
                       (axs[2], vin, f"vertical fraction (r < {radius:g} µm)"), (axs[3], h, "height [µm]")):
        errorbar(ax, x, [d[v] for v in variants], "last frame", ls="none")
        ax.set_xticks(x, variants)
        ax.set(ylabel=lab)
    fig.suptitle(f"claim 8: patterned gel ({what}; 20 kPa with a 2 kPa cylinder of radius {radius:g} µm), "
                 "mean ± 95% CI over seeds", fontsize=9)
    save(fig, out, f"repro_claim8_patterned{suffix}.png", files)
    for v in variants:
        print(f"  {ws.name} {v}: bleb {fmt(bleb[v])} µm, vertical fraction {fmt(vf[v])} (over the cylinder's "
              f"footprint {fmt(vin[v])}), height {fmt(h[v])} µm at "
              f"{time_label(ws, [i for i in last if ws.tab['variant'][i] == v])}")
    ref = next((v for v in variants if "cylinder" in str(v)), None)
    for v in variants:
        if ref is not None and v != ref:
            print(f"  {ws.name} {ref} − {v} (Welch 95%): bleb {welch(bleb[ref], bleb[v])} µm, "
                  f"vertical fraction {welch(vf[ref], vf[v])}, over the footprint {welch(vin[ref], vin[v])}")
    if frames:
        fig, axs = plt.subplots(len(frames), 1, figsize=(8, 2.3 * len(frames)), squeeze=False, sharex=True, sharey=True)
        for ax, v in zip(axs[:, 0], [v for v in variants if v in frames]):
            seed, fr = frames[v]
            section(ax, fr, f"{v}, seed {seed}")
            for xr in (-radius, radius):
                ax.axvline(xr, color="C3", lw=0.8, ls="--")
        fig.suptitle(f"claim 8: cross-sections ({what}; dashed: the soft cylinder's wall, r = {radius:g} µm)",
                     fontsize=9)
        save(fig, out, f"repro_claim8_sections{suffix}.png", files)


def claim9(W, out, files):
    """Division events (warpfilm.divisions) of the point-law runs: unstable fraction per seed and
    the daughters' axis angle, faster rotation speed and mean τ_eq against the time since the
    division, mean ± 95% CI over the events of each class."""
    from warpfilm.divisions import Divisions

    ws = W["divisions-small"]
    idx = ws.select(variant="point")
    if not len(idx):
        print("  divisions-small: no finished point-law run")
        return
    fracs, events = [], []
    for rid in ws.runs(idx):
        frs = frames_of(ws, rid)
        if len(frs) < 2:
            continue
        dv = Divisions(window_s=DIVISION_WINDOW_S, unstable_deg=UNSTABLE_DEG).compute(frs)
        c = dv.counts()
        fracs.append(dv.unstable_fraction())
        events += dv.events
        print(f"  run {rid}: {len(dv.events)} divisions: {c['unstable']} unstable, {c['stable']} stable, "
              f"{c['open']} open (window {DIVISION_WINDOW_S:g} s, θ ≥ {UNSTABLE_DEG:g}°)")
    if not events:
        print("  no run files with divisions to follow")
        return
    print(f"  unstable fraction (θ between the daughters' axes reaches {UNSTABLE_DEG:g}° within "
          f"{DIVISION_WINDOW_S / 60:g} min): {fmt(fracs)} over seeds")
    decided = [e for e in events if e.state != "open"]
    th = np.array([e.max_theta_deg for e in decided])
    print(f"  largest θ within the window over the {len(decided)} decided events: quartiles "
          + ", ".join(f"{q:.1f}°" for q in np.percentile(th, [25, 50, 75]))
          + "; fraction reaching " + ", ".join(f"{a:g}°: {np.mean(th >= a):.2f}" for a in (15.0, 30.0, 45.0)))
    plt = _plt()
    fig, axs = plt.subplots(1, 4, figsize=(15, 3.4))
    for state in ("stable", "unstable"):
        evs = [e for e in events if e.state == state]
        if not evs:
            continue
        gap = float(np.median([g for e in events for g in np.diff(e.t)])) if any(len(e.t) > 1 for e in events) else 1.0
        ts = sorted({int(round(float(t) / gap)) for e in evs for t in e.t})  # times binned to whole frame gaps
        traces = (("θ [deg]", lambda e: e.theta_deg), ("faster |ω| [deg/min]", lambda e: np.nanmax(e.omega_deg_min, axis=1)),
                  ("daughters' mean τ_eq [Pa]", lambda e: np.nanmean(e.tau_eq, axis=1)),
                  ("higher tilt [deg]", lambda e: np.nanmax(e.tilt_deg, axis=1)))
        for ax, (lab, get) in zip(axs, traces):
            groups = [[float(get(e)[k]) for e in evs for k in range(len(e.t)) if int(round(float(e.t[k]) / gap)) == t]
                      for t in ts]
            m, h = errorbar(ax, np.array(ts) * gap / 60.0, groups, f"{state} ({len(evs)})")
            ax.set(xlabel="time since the division [min]", ylabel=lab)
        om = [float(np.nanmax(e.omega_deg_min)) for e in evs]
        tau = [float(np.nanmean(e.tau_eq[0])) for e in evs]
        ln = [float(np.mean(e.length[0])) for e in evs]
        print(f"  {state}: {len(evs)} events; daughters' length at the first frame {fmt(ln)} µm, peak |ω| "
              f"{fmt(om)} deg/min, mean τ_eq at the first frame {fmt(tau)} Pa (mean ± 95% CI over events)")
        late = [[k for k in range(len(e.t)) if float(e.t[k]) >= 300.0] for e in evs]  # from 5 min on
        tilt = [float(np.nanmean(np.nanmax(e.tilt_deg, axis=1)[k])) for e, k in zip(evs, late) if k]
        tau_l = [float(np.nanmean(np.nanmean(e.tau_eq, axis=1)[k])) for e, k in zip(evs, late) if k]
        print(f"  {state}, from 5 min after the division to the window's end: higher daughter's tilt {fmt(tilt)} deg, "
              f"daughters' mean τ_eq {fmt(tau_l)} Pa (each event's mean over those frames; mean ± 95% CI over events)")
    for ax in axs:
        ax.legend(fontsize=7)
    fig.suptitle("claim 9: the daughters after a division (divisions-small, point law), mean ± 95% CI over events",
                 fontsize=9)
    save(fig, out, "repro_claim9_divisions.png", files)


def claim10(W, out, files):
    """Vertical fraction against N and alignment over time, point vs line contact law (paper
    size and the CPU-size divisions-small)."""
    for name, suffix, what in (("contact-law", "", "G-II"), ("divisions-small", "_small", "G-II, g2-small")):
        if name in W:
            _contact_law(W[name], out, files, f"repro_claim10_contact_law{suffix}.png", what)


def _contact_law(ws, out, files, fname, what):
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
    last = ws.last()
    res = {}
    for v in ws.values("variant"):
        idx = ws.select(variant=v)
        band(axs[0], ws, idx, ws.f("time_h"), "vertical_fraction", v)
        band(axs[1], ws, idx, ws.f("time_h"), "mean_alignment", v)
        first = []
        for rid, rows in ws.runs(idx).items():
            vfr, N = ws.f("vertical_fraction", rows), ws.f("count", rows)
            hit = np.flatnonzero(vfr > 0)
            first.append(N[hit[0]] if len(hit) else np.nan)
        ii = [i for i in last if ws.tab["variant"][i] == v]
        res[v] = (ws.f("vertical_fraction", ii), ws.f("mean_alignment", ii), first)
        print(f"  {ws.name} {v}: vertical fraction {fmt(res[v][0])}, alignment {fmt(res[v][1])} at "
              f"{time_label(ws, ii)}; N at the first vertical cell {fmt(first)}")
    if "point" in res and "line" in res:
        print(f"  {ws.name} line − point: vertical fraction {welch(res['line'][0], res['point'][0])}, alignment "
              f"{welch(res['line'][1], res['point'][1])}, first-vertical N {welch(res['line'][2], res['point'][2])}")
    for ax, lab in zip(axs, ("vertical fraction", "⟨|n̂₁·n̂_c|⟩")):
        ax.set(xlabel="t [h]", ylabel=lab)
        ax.legend(fontsize=7)
    fig.suptitle(f"claim 10: point vs line contact law ({what}), mean ± 95% CI over seeds", fontsize=9)
    save(fig, out, fname, files)


# ---------------------------------------------------------------- driver
