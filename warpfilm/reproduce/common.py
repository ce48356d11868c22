"""The shared part of the reproduction's figures (``warpfilm.reproduce.figures``): the claims and
their studies, the workspaces and tables as the figures read them, the statistics (mean ± 95 % t
interval, Welch) and the plotting helpers."""
from __future__ import annotations

import json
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
    "lateral-compression": (("lateral-compression", "", "G-II, paper size, graded gel"),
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
