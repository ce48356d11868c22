"""Figures of docs/reproduction.md (issues 30, 38) from the study workspaces: one function per claim.

Each claim of the source paper that docs/reproduction.md tracks is measured by built-in studies
(``warpfilm studies``). This script reads their workspaces — the table through the
``warpfilm.study`` API (``open_workspace`` + ``table_rows``, i.e. every point's own
observables, so a study still running or interrupted shows what is done; ``read_table`` of
``results.parquet`` where the study file no longer loads), and, for profiles and stress
directions, the last frame of each point's run file (``warpfilm.profiles``) — and writes one
figure per claim that has data to ``docs/img/repro_claim<N>_<what>.png``, printing the numbers
(replica mean ± 95% t interval, n seeds) under each. For a claim whose studies have no
workspace it prints what to run::

    claim 4 (boundary shear stress, adhesion on/off): no workspace studies/adhesion-onoff: run `warpfilm study adhesion-onoff --out studies/adhesion-onoff`

and it exits 0 when nothing is there (1 only if a figure failed).

    python benchmarks/reproduction.py [--root studies] [--ws NAME=DIR ...] [--out docs/img] [--claims 2 4]
    warpfilm reproduce --report                     # the same figures, with tables, from a reproduce workspace

``--root``: the folder holding one workspace per study, named by the study (default ``studies``,
relative to the current directory: run it from the repository root); ``--ws NAME=DIR`` gives one
study's workspace elsewhere. Claims and their studies:

 1 G-II growth phases           adhesion-onoff (variant "Gamma 50": the default g2, graded gel);
                                dome-lens-medium's 1 kPa points (CPU size: 9 h, fast preset)
 2 dome-to-lens                 substrate-adhesion-dome-lens; gel-modulus, dome-lens-medium and
                                dome-lens-sigma-medium (CPU size: Σ₀ 150, and 10, 50 pN/µm) if present
 3 stress profiles G-I, G-II    adhesion (Gamma 50 = g1), adhesion-onoff ("Gamma 50"); dome-lens-medium's
                                1 kPa points and adhesion-medium's Gamma 50 (CPU size; the fast preset's
                                stresses are biased, shape only)
 4 boundary shear stress        adhesion-onoff; adhesion-onoff-medium (CPU size: source's box, 9 h, fast preset)
 5 bipolar boundary layer       adhesion, shell-modulus; adhesion-medium, shell-modulus-medium (CPU size:
                                G-I in the source's box, 9 h, fast preset)
 6 alignment, stress direction  adhesion-onoff ("Gamma 50"); adhesion-onoff-medium ("Gamma 50", CPU size)
 7 lateral compression          lateral-compression; lateral-compression-medium (CPU size: 60 x 60 x 30 µm
                                uniform gel, t0 = 6 h, fast preset) and lateral-compression-late-medium
                                (80 x 80 x 40 µm, t0 = 8 h)
 8 patterned gel                patterned-gel; patterned-gel-medium (CPU size: a 10 µm cylinder, 9 h)
 9 division                     divisions-small (CPU size: g2-small, cells every 5 min; warpfilm.divisions)
10 contact law                  contact-law; divisions-small (CPU size)

The paper-size studies of ``warpfilm reproduce`` (``repro-claim*-paper``) stand in for the older
paper-size studies of the same claims (``ROLES``: repro-claim346-paper for adhesion-onoff, ...)
where those have no workspace. A study without a workspace may be read from its table alone
(``tables=``: a folder of ``study_<name>.csv``, e.g. benchmarks/results): the figures that need
run files then say so.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]  # the repository (an editable install) for benchmarks/results
PHASES = (6, 100, 200, 2000)  # experimental phase boundaries on glass (Drescher et al. 2016; docs/model.md §9a)
GLASS_JSON = ROOT / "benchmarks" / "results" / "verticalization_cpu2000.json"
REF_VARIANT = "Gamma 50"  # adhesion-onoff's default-g2 variant: the G-II reference runs
MEDIUM = "dome-lens-medium"  # the CPU-size G-II study (source's box, graded gel, 9 h, fast preset)
MEDIUM_LABEL = "G-II in gel (graded, 9 h, fast preset)"
#: the paper-size study of a claim and its CPU-size counterpart (source's box, 9 h, fast preset):
#: (workspace name, figure-name suffix, what the figure title says of its size)
SIZES = {
    "adhesion-onoff": (("adhesion-onoff", "", "G-II, paper size"),
                       ("adhesion-onoff-medium", "_medium", "G-II, source's box, 9 h, fast preset")),
    "lateral-compression": (("lateral-compression", "", "G-II, paper size, uniform gel"),
                            ("lateral-compression-medium", "_medium", "G-II, 60 × 60 × 30 µm uniform gel, fast preset"),
                            ("lateral-compression-late-medium", "_late_medium",
                             "G-II, 80 × 80 × 40 µm uniform gel, t₀ = 8 h, fast preset")),
    "patterned-gel": (("patterned-gel", "", "G-II, paper size"),
                      ("patterned-gel-medium", "_medium", "G-II, source's box, 9 h, fast preset")),
}
STEP_CHECK_7 = "lateral-compression-medium-block"  # claim 7's fast preset against block 1.8 s, paired per seed
DIVISION_WINDOW_S = 1200.0  # claim 9: each pair followed 20 min (a third of the doubling time)
UNSTABLE_DEG = 30.0  # claim 9: the daughters' axis angle that makes a division unstable
T_DOUBLE = 3600.0  # s, the model's doubling time (docs/model.md §13) when the scene does not say

#: claim → (title, studies it reads, figure function name)
CLAIMS = {
    1: ("G-II growth phases", ["repro-claim346-paper", "adhesion-onoff", "dome-lens-medium"], "claim1"),
    2: ("dome-to-lens", ["repro-claim2-paper", "substrate-adhesion-dome-lens", "gel-modulus", "dome-lens-medium",
                         "dome-lens-sigma-medium"], "claim2"),
    3: ("stress profiles G-I and G-II", ["repro-claim5-gamma-paper", "adhesion", "repro-claim346-paper",
                                         "adhesion-onoff", "dome-lens-medium", "adhesion-medium"], "claim3"),
    4: ("boundary shear stress, adhesion on/off", ["repro-claim346-paper", "adhesion-onoff", "adhesion-onoff-medium"],
        "claim4"),
    5: ("bipolar boundary layer", ["repro-claim5-gamma-paper", "adhesion", "repro-claim5-e0-paper", "shell-modulus",
                                   "adhesion-medium", "shell-modulus-medium"], "claim5"),
    6: ("alignment and principal stress direction", ["repro-claim346-paper", "adhesion-onoff", "adhesion-onoff-medium"],
        "claim6"),
    7: ("lateral compression", ["repro-claim7-paper", "lateral-compression", "lateral-compression-medium",
                                "lateral-compression-late-medium", "lateral-compression-medium-block"], "claim7"),
    8: ("patterned gel", ["repro-claim8-paper", "patterned-gel", "patterned-gel-medium"], "claim8"),
    9: ("division configurations", ["divisions-small"], "claim9"),
    10: ("contact law", ["repro-claim10-paper", "contact-law", "divisions-small"], "claim10"),
}
#: the reproduce command's paper-size study → the older paper-size study whose role it takes in
#: the claim functions below (used where the older one has no workspace)
ROLES = {"repro-claim346-paper": "adhesion-onoff", "repro-claim5-gamma-paper": "adhesion",
         "repro-claim5-e0-paper": "shell-modulus", "repro-claim8-paper": "patterned-gel",
         "repro-claim10-paper": "contact-law", "repro-claim7-paper": "lateral-compression"}


def with_roles(W: dict) -> dict:
    """``W`` with each repro-claim*-paper workspace also under its older study's name (``ROLES``),
    where that name has none."""
    W = dict(W)
    for new, old in ROLES.items():
        if new in W and old not in W:
            W[old] = W[new]
    return W


# ---------------------------------------------------------------- workspaces and tables
class Workspace:
    """One study's workspace: its done rows as columns (numpy object arrays), its points."""

    def __init__(self, name, path, rows, points, total, spec=None, source=None):
        self.name, self.path, self.points, self.total = name, Path(path), points, total
        self.spec = list(spec or points.values())  # the study's points (Point), for point_data by values
        self.source = source or str(path)  # what was read: a workspace or a table file
        done = [r for r in rows if r.get("status") == "done"]
        cols = list(dict.fromkeys(k for r in done for k in r))
        self.tab = {c: np.array([r.get(c) for r in done], dtype=object) for c in cols}
        self.n_done = len({r["run_id"] for r in done})

    def __len__(self):
        return len(self.tab.get("run_id", ()))

    def f(self, col, idx=None):
        """Column ``col`` as floats (NaN where missing)."""
        v = self.tab.get(col)
        if v is None:
            return np.full(len(self) if idx is None else len(idx), np.nan)
        v = v if idx is None else v[idx]
        return np.array([np.nan if x is None else float(x) for x in v], dtype=float)

    def select(self, **eq):
        """Row indices whose columns equal the given values (floats compared with isclose)."""
        ok = np.ones(len(self), bool)
        for k, want in eq.items():
            col = self.tab.get(k)
            if col is None:
                return np.zeros(0, int)
            if isinstance(want, (int, float)) and not isinstance(want, bool):
                ok &= np.array([x is not None and np.isclose(float(x), want) for x in col])
            else:
                ok &= np.array([x == want for x in col])
        return np.flatnonzero(ok)

    def last(self, idx=None):
        """Of the rows ``idx`` (default all), each run's row at its last time."""
        idx = np.arange(len(self)) if idx is None else np.asarray(idx)
        best = {}
        t = self.f("time_h")
        for i in idx:
            rid = self.tab["run_id"][i]
            if rid not in best or t[i] > t[best[rid]]:
                best[rid] = i
        return np.array(sorted(best.values()), dtype=int)

    def runs(self, idx=None):
        """{run_id: row indices sorted by time} of the rows ``idx``."""
        idx = np.arange(len(self)) if idx is None else np.asarray(idx)
        t = self.f("time_h")
        out = {}
        for i in idx:
            out.setdefault(self.tab["run_id"][i], []).append(i)
        return {k: np.array(sorted(v, key=lambda i: t[i])) for k, v in out.items()}

    def values(self, col):
        v = self.tab.get(col)
        if v is None:
            return []
        u = list(dict.fromkeys(v))
        try:
            return sorted(u)
        except TypeError:
            return u

    def point_data(self, run_id) -> dict:
        """The scene of a point: by its id, else (a table whose ids are not this code's, e.g. a
        CSV) the study point with the row's seed and axis values."""
        p = self.points.get(run_id)
        if p is not None:
            return p.data
        rows = np.flatnonzero(self.tab.get("run_id", np.zeros(0, dtype=object)) == run_id)
        if not len(rows) or not self.spec:
            return {}
        i = rows[0]
        for q in self.spec:
            if _same(self.tab.get("seed", [None] * (i + 1))[i], q.seed) and all(
                    k in self.tab and _same(self.tab[k][i], v) for k, v in q.values.items()):
                return q.data
        return {}

    def run_file(self, run_id) -> Path:
        return self.path / "points" / run_id / "run.h5"


def _same(a, b) -> bool:
    """Two table values equal (numbers to a relative 1e-9, else as text)."""
    try:
        return abs(float(a) - float(b)) <= 1e-9 * max(abs(float(a)), abs(float(b)), 1e-300)
    except (TypeError, ValueError):
        return str(a) == str(b)


_TEXT_COLUMNS = {"study", "run_id", "variant", "status", "error", "device"}  # never numbers (a run id may be digits)


def _num(v):
    """A CSV cell as a number where it is one (``nan`` too), else the text."""
    try:
        return int(v) if v.lstrip("-").isdigit() else float(v)
    except ValueError:
        return v


def load_table_csv(name, path):
    """A study's table as CSV (``results.csv``, or benchmarks/results/study_<name>.csv): a
    ``Workspace`` without run files, its points from the built-in study of that name if any."""
    import csv

    from warpfilm.study import builtin_studies, load_study

    with open(path, newline="") as fh:
        rows = [{k: (v if k in _TEXT_COLUMNS else _num(v)) for k, v in r.items()} for r in csv.DictReader(fh)]
    spec = load_study(name).points if name in builtin_studies() else []
    total = len(spec) or len({r["run_id"] for r in rows})
    return Workspace(name, Path(path).parent, rows, {}, total, spec=spec, source=str(path))


def load_workspace(name, path, table=None):
    """The workspace at ``path`` (a ``Workspace``), or None when there is none; ``table``: a
    CSV table of the study to read when there is no workspace (no run files then)."""
    from warpfilm.study import open_workspace, read_table, table_rows

    path = Path(path)
    if not (path / "study.toml").is_file() and not (path / "results.parquet").is_file():
        return load_table_csv(name, table) if table is not None and Path(table).is_file() else None
    if (path / "study.toml").is_file():
        try:
            ws, st = open_workspace(path)
            return Workspace(name, ws, table_rows(ws, st), {p.id: p for p in st.points}, len(st.points))
        except Exception as e:  # a study file that no longer validates: fall back to its last table
            if not (path / "results.parquet").is_file():
                raise
            print(f"  {path}: study file does not load ({' '.join(str(e).split())}); using results.parquet")
    if (path / "results.parquet").is_file():
        tab, _ = read_table(path)
        keys = list(tab)
        rows = [dict(zip(keys, vals)) for vals in zip(*[tab[k] for k in keys])]
        return Workspace(name, path, rows, {}, len({r["run_id"] for r in rows}))
    return None


def last_frame(ws: Workspace, run_id):
    """The last frame of a point's run file with its cells read into memory (a small object
    with ``.time`` and ``.cells``), or None when the file is missing or unreadable."""
    import warpfilm as wf

    f = ws.run_file(run_id)
    if not f.is_file():
        return None
    try:
        with wf.open_run(f) as run:
            frames = run.frames
            if not frames:
                return None
            fr = frames[-1]
            return _Frame(fr.time, {k: np.asarray(v) for k, v in fr.cells.items()})
    except Exception as e:
        print(f"  {f}: cannot read ({' '.join(str(e).split())})")
        return None


def frames_of(ws: Workspace, run_id):
    """Every frame of a point's run file, cells in memory (list of ``_Frame``; [] if missing)."""
    import warpfilm as wf

    f = ws.run_file(run_id)
    if not f.is_file():
        return []
    try:
        with wf.open_run(f) as run:
            return [_Frame(fr.time, {k: np.asarray(v) for k, v in fr.cells.items()}) for fr in run.frames]
    except Exception as e:
        print(f"  {f}: cannot read ({' '.join(str(e).split())})")
        return []


class _Frame:
    def __init__(self, time, cells):
        self.time, self.cells = float(time), cells


# ---------------------------------------------------------------- statistics and printing
def ci(values):
    from warpfilm.study import mean_ci

    return mean_ci([v for v in values if v is not None and np.isfinite(v)])


def fmt(values, digits=3):
    m, h, n = ci(values)
    if n == 0:
        return "n/a (n = 0)"
    if not np.isfinite(h):
        return f"{m:.{digits}g} (n = {n})"
    return f"{m:.{digits}g} ± {h:.{digits - 1}g} (n = {n})"


def welch(a, b, digits=3):
    from warpfilm.study import diff_ci

    d, h = diff_ci(a, b)
    return f"{d:+.{digits}g} ± {h:.{digits - 1}g}" if np.isfinite(h) else f"{d:+.{digits}g} (no interval)"


def errorbar(ax, xs, groups, label, **kw):
    """Plot mean ± 95% CI of each list in ``groups`` (aligned with ``xs``)."""
    st = [ci(g) for g in groups]
    m = np.array([s[0] for s in st])
    h = np.array([s[1] for s in st])
    kw.setdefault("marker", "o")
    ax.errorbar(xs, m, yerr=np.where(np.isfinite(h), h, 0.0), ms=4, capsize=3, label=label, **kw)
    return m, h


def band(ax, ws: Workspace, idx, x_of, ycol, label):
    """Mean ± 95% CI across runs of column ``ycol`` (or an array over all rows) against ``x_of``
    (a function of the row, or an array over all rows) over the rows ``idx`` (runs matched by
    their x, e.g. the frame time)."""
    byx = {}
    y = ws.f(ycol) if isinstance(ycol, str) else np.asarray(ycol, dtype=float)
    xa = None if callable(x_of) else np.asarray(x_of, dtype=float)
    for i in idx:
        x = round(float(x_of(i) if xa is None else xa[i]), 6)
        if np.isfinite(x) and np.isfinite(y[i]):
            byx.setdefault(x, []).append(y[i])
    if not byx:
        return
    xs = sorted(byx)
    st = [ci(byx[x]) for x in xs]
    m = np.array([s[0] for s in st])
    h = np.array([s[1] if np.isfinite(s[1]) else 0.0 for s in st])
    (line,) = ax.plot(xs, m, label=label)
    ax.fill_between(xs, m - h, m + h, color=line.get_color(), alpha=0.25, lw=0)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, out: Path, name: str, files: list):
    out.mkdir(parents=True, exist_ok=True)
    f = out / name
    if not fig.legends:  # a figure-level legend has laid itself out
        fig.tight_layout()
    fig.savefig(f, dpi=110)
    _plt().close(fig)
    files.append(f)
    print(f"  wrote {f}")


def time_label(ws: Workspace, idx):
    t = ws.f("time_h", idx)
    t = t[np.isfinite(t)]
    return f"{t.min():g}–{t.max():g} h" if len(t) and t.min() != t.max() else (f"{t[0]:g} h" if len(t) else "?")


# ---------------------------------------------------------------- one function per claim
def glass_reference():
    """Claim 1's measured part: the colony on glass (no gel), benchmarks/verticalization.py's
    JSON (4 seeds, docs/model.md §9a), as replica mean ± 95% t interval."""
    if not GLASS_JSON.is_file():
        print(f"  glass reference: {GLASS_JSON} missing (python benchmarks/verticalization.py --cells 2000)")
        return
    d = json.loads(GLASS_JSON.read_text())
    runs = d["runs"]
    ratio = [np.mean([e["p_par_local_Pa"] / e["p_par_layer_Pa"] for e in r["events"]]) for r in runs if r["events"]]
    local = [np.mean([e["p_par_local_Pa"] for e in r["events"]]) for r in runs if r["events"]]
    print(f"  glass, no gel ({GLASS_JSON.relative_to(ROOT)}, {d.get('date', '?')}): N at the first vertical cell "
          f"{fmt([r['first_vertical_N'] for r in runs])}, at 10% vertical {fmt([r['N_10pct_vertical'] for r in runs])}; "
          f"fewest on the glass at N <= 100 {fmt([r['min_on_glass_N_le_100'] for r in runs])}; bottom-layer p_par "
          f"next to the first five events {fmt(local)} Pa, {fmt(ratio)} x the layer's mean")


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
            groups = [[ang[i] for i in ii if np.isclose(mod[i], m)] for m in mods]
            errorbar(ax, mods, groups, f"{MEDIUM_LABEL}, Σ₀ = {float(s0):g}", ls=":", marker="sv"[k % 2])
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


def section(ax, fr, title, half_width=2.0):
    """An x–z cross-section of a frame: the axes of the cells within ``half_width`` [µm] of the
    colony's mean y, drawn as thick segments, the glass at z = 0."""
    c = fr.cells
    pos, d, L = c["position"], c["director"], c["length"]
    cy = np.mean(pos[:, 1]) if len(pos) else 0.0
    sl = np.abs(pos[:, 1] - cy) < half_width
    for p, n, ln in zip(pos[sl], d[sl], L[sl]):
        a, b = p - 0.5 * ln * n, p + 0.5 * ln * n
        ax.plot([a[0], b[0]], [a[2], b[2]], lw=2.5, solid_capstyle="round", color="C0")
    ax.axhline(0.0, color="k", lw=1)
    ax.set(aspect="equal", xlabel="x [µm]", ylabel="z [µm]",
           title=f"{title}, t = {fr.time / 3600:g} h, |y − ȳ| < {half_width:g} µm ({int(sl.sum())} cells)")
    ax.title.set_fontsize(8)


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
def claim_figures(c: int, W: dict, out: Path, files: list) -> bool:
    """Claim ``c``'s figures (into ``out``, appended to ``files``) and printed numbers from the
    workspaces ``W`` (study name → ``Workspace``, the claim's studies that have data). False if
    its figure function failed (the error is printed; the other claims go on)."""
    if c == 1:
        glass_reference()
    if not W:
        return True
    try:
        globals()[CLAIMS[c][2]](with_roles(W), out, files)
    except Exception as e:  # one claim's figure failing does not stop the others
        print(f"  figure failed: {type(e).__name__}: {' '.join(str(e).split())}")
        return False
    return True


def load_claim_workspaces(c: int, where: dict, loaded: dict, tables: dict | None = None) -> dict:
    """The workspaces of claim ``c``'s studies that have finished points (name → ``Workspace``),
    printing for each study what there is or what to run. ``where``: name → workspace folder;
    ``loaded``: a cache shared between claims; ``tables``: name → a CSV table read where a
    study has no workspace."""
    W = {}
    for n in CLAIMS[c][1]:
        if n not in loaded:
            loaded[n] = load_workspace(n, where[n], (tables or {}).get(n))
        ws = loaded[n]
        if ws is None and n.startswith("repro-"):
            print(f"  no workspace {where[n]}: run `warpfilm reproduce --claims {c}` (study {n})")
        elif ws is None:
            print(f"  no workspace {where[n]}: run `warpfilm study {n} --out {where[n]}`")
        elif ws.n_done == 0:
            print(f"  {where[n]}: no finished point yet (0 of {ws.total}): `warpfilm study {where[n]}` resumes it")
        else:
            print(f"  {ws.source}: {ws.n_done} of {ws.total} points done")
            W[n] = ws
    return W


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", default="studies", help="folder of the workspaces, one per study named by it "
                    "(default: studies, relative to the current directory)")
    ap.add_argument("--ws", action="append", default=[], metavar="NAME=DIR",
                    help="the workspace of study NAME (repeatable; overrides --root for it)")
    ap.add_argument("--tables", default=None, metavar="DIR",
                    help="a folder of study_<name>.csv tables read for a study without a workspace "
                         "(e.g. benchmarks/results; no run files: the figures that need them say so)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "img"), help="figure folder (default: docs/img)")
    ap.add_argument("--claims", type=int, nargs="+", default=sorted(CLAIMS), help="claims to do (default: all)")
    args = ap.parse_args(argv)
    given = {}
    for s in args.ws:
        if "=" not in s:
            ap.error(f"--ws {s!r}: expected NAME=DIR")
        k, v = s.split("=", 1)
        given[k.strip()] = v.strip()
    bad = [c for c in args.claims if c not in CLAIMS]
    if bad:
        ap.error(f"--claims: no claim {bad}; claims are {sorted(CLAIMS)}")
    out = Path(args.out)
    names = {n for c in CLAIMS.values() for n in c[1]}
    where = {n: Path(given.get(n, Path(args.root) / n)) for n in names}
    tables = {n: Path(args.tables) / f"study_{n}.csv" for n in names} if args.tables else None
    loaded = {}
    files, failed = [], []
    for c in args.claims:
        print(f"claim {c} ({CLAIMS[c][0]}):")
        W = load_claim_workspaces(c, where, loaded, tables)
        if not claim_figures(c, W, out, files):
            failed.append(c)
    print(f"{len(files)} figure(s) written" + (f" to {out}" if files else "") +
          (f"; claims {failed} failed" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
