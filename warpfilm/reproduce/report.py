"""``warpfilm reproduce --report``: per claim, docs-ready markdown tables (each setting of each
study at each run's last frame: mean ± 95 % t interval over seeds, n; a setting with no finished
seed marked *missing*, one with fewer than the study's seeds says how many), the claim's figures
(``figures``) and the numbers they print, for every size with data, each table saying its size."""
from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import numpy as np

from . import figures
from .claims import CLAIMS, SIZE_NOTE, SIZES


def _fmt(m, h, n, digits=3) -> str:
    if n == 0:
        return "missing"
    if not math.isfinite(h):
        return f"{m:.{digits}g} (n = 1)"
    return f"{m:.{digits}g} ± {h:.{digits - 1}g}"


def _columns(ws, wanted) -> list:
    cols = []
    for c in wanted:
        if c.endswith("*"):
            cols += [k for k in ws.tab if str(k).startswith(c[:-1])]
        elif c in ws.tab:
            cols.append(c)
    return list(dict.fromkeys(cols))


def study_table(ws, name: str, spec, columns) -> str:
    """A markdown table of study ``name``: one row per setting of its axes (``spec``: its
    ``Study``), each column an observable at each seed's last frame (mean ± 95 % t interval over
    the seeds done; ``missing`` where none is). ``ws``: its ``figures.Workspace`` or None."""
    from ..study import mean_ci

    axes = [a.field for a in spec.axes]
    settings = {}
    for p in spec.points:
        settings.setdefault(p.index, (p.values, []))[1].append(p.seed)
    cols = _columns(ws, columns) if ws is not None else [c[:-1] + "deg" if c.endswith("*") else c for c in columns]
    cols = [c for c in cols if c in spec.columns]  # the study's own observables only
    head = [a if a != "variant" else next((x.label for x in spec.axes if x.field == "variant"), "variant")
            for a in axes] + ["seeds done"] + cols
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    last = ws.last() if ws is not None and len(ws) else np.zeros(0, int)
    times = []
    for k in sorted(settings):
        values, seeds = settings[k]
        idx = [i for i in last if all(a in ws.tab and figures._same(ws.tab[a][i], values[a]) for a in axes)
               and any(figures._same(ws.tab["seed"][i], s) for s in seeds)] if ws is not None else []
        times += [float(t) for t in ws.f("time_h", idx)] if idx else []
        cells = [_axis_text(values[a]) for a in axes] + [f"{len(idx)} of {len(seeds)}"]
        for c in cols:
            m, h, n = mean_ci([v for v in ws.f(c, idx) if np.isfinite(v)]) if idx else (math.nan, math.nan, 0)
            cells.append(_fmt(m, h, n) if idx else "missing")
        lines.append("| " + " | ".join(cells) + " |")
    t = sorted(set(round(x, 3) for x in times if math.isfinite(x)))
    when = (f"{t[0]:g} h" if len(t) == 1 else f"{t[0]:g}–{t[-1]:g} h") if t else "no run finished"
    return "\n".join(lines), when


def _axis_text(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def write_report(sources: dict, out, claims=None, sizes=SIZES, tables=None, stream=None) -> Path:
    """The report of ``claims`` (default all) into ``out``/report.md and ``out``/img/. ``sources``:
    study name → workspace folder (the first with data wins; a reproduce workspace gives one
    per study under studies/); ``tables``: study name → a CSV table read where a study has no
    workspace. Returns the report's path."""
    import sys

    from ..study import builtin_studies, load_study

    stream = stream or sys.stdout
    out = Path(out)
    img = out / "img"
    claims = sorted(CLAIMS) if claims is None else list(claims)
    loaded = {}
    doc = ["# Reproduction report (warpfilm reproduce --report)", "",
           "Per claim of docs/reproduction.md and per size, each study's settings at each run's last frame: mean ± 95 % "
           "t interval over the seeds done (n in the column *seeds done*; *missing*: no seed done). The figures and the "
           "numbers under them come from warpfilm.reproduce.figures. Sizes:", ""]
    doc += [f"- **{s}**: {SIZE_NOTE[s]}" for s in sizes] + [""]
    for c in claims:
        cl = CLAIMS[c]
        doc += [f"## Claim {c} — {cl.title}", ""]
        W = {}
        for size in sizes:
            names = cl.studies(size)
            if not names:
                doc += [f"### {size} size", "", f"No {size}-size study is declared for this claim.", ""]
                continue
            doc += [f"### {size} size", ""]
            for name in names:
                spec = load_study(name) if name in builtin_studies() else None
                if name not in loaded:
                    path = sources.get(name, Path("studies") / name)
                    with contextlib.redirect_stdout(io.StringIO()):
                        loaded[name] = figures.load_workspace(name, path, (tables or {}).get(name))
                ws = loaded[name]
                have = ws is not None and ws.n_done > 0
                if have:
                    W[name] = ws
                src = ws.source if ws is not None else "no workspace"
                if spec is None:
                    doc += [f"`{name}`: not a built-in study ({src}).", ""]
                    continue
                tab, when = study_table(ws if have else None, name, spec, cl.columns)
                ndone = ws.n_done if ws is not None else 0
                at = f", at {when}" if have else ""
                doc += [f"**`{name}`** ({size} size; {ndone} of {len(spec.points)} runs done{at}; from {src}). "
                        f"{spec.description}", "", tab, ""]
        # the claim's studies of every size for its figures (and any older study of the claim)
        buf = io.StringIO()
        files = []
        with contextlib.redirect_stdout(buf):
            where = {n: sources.get(n, Path("studies") / n) for n in figures.CLAIMS[c][1]}
            Wf = figures.load_claim_workspaces(c, where, {**{k: v for k, v in loaded.items()}}, tables)
            ok = figures.claim_figures(c, Wf, img, files)
        for f in files:
            doc += [f"![claim {c}: {f.stem}](img/{f.name})"]
        if files:
            doc += [""]
        text = buf.getvalue().strip()
        if text:
            doc += ["Numbers (warpfilm.reproduce.figures):", "", "```", text, "```", ""]
        if not ok:
            doc += ["*The figure function failed (above).*", ""]
    out.mkdir(parents=True, exist_ok=True)
    path = out / "report.md"
    path.write_text("\n".join(doc) + "\n")
    stream.write(f"wrote {path} ({len(claims)} claims) and {len(list(img.glob('*.png'))) if img.is_dir() else 0} "
                 f"figures in {img}\n")
    return path


def sources_from(workspaces=(), root=None, given=None) -> dict:
    """study name → workspace folder: ``given`` (NAME=DIR) first, then each reproduce workspace's
    studies/<name> in order (the first that has the study), then ``root``/<name>."""
    out = dict(given or {})
    for ws in workspaces:
        d = Path(ws) / "studies"
        if d.is_dir():
            for sd in sorted(d.iterdir()):
                if (sd / "study.toml").is_file():
                    out.setdefault(sd.name, sd)
        elif (Path(ws) / "study.toml").is_file():  # a study workspace: by its study's name
            import json

            name = json.loads((Path(ws) / "study.json").read_text()).get("name", Path(ws).name)
            out.setdefault(name, Path(ws))
    if root is not None:
        names = {n for c in figures.CLAIMS.values() for n in c[1]}
        for n in names:
            if (Path(root) / n).is_dir():
                out.setdefault(n, Path(root) / n)
    return out
