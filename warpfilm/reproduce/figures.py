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
import sys
from pathlib import Path

from .common import (  # noqa: F401  (re-exported: the report and benchmarks/reproduction.py read them)
    CLAIMS,
    ROOT,
    Workspace,
    _same,
    glass_reference,
    load_table_csv,
    load_workspace,
    with_roles,
)
from .figures_events import claim7, claim8, claim9, claim10
from .figures_shape import claim1, claim2
from .figures_stress import claim3, claim4, claim5, claim6

#: claim number → its figure function
CLAIM_FIGURES = {1: claim1, 2: claim2, 3: claim3, 4: claim4, 5: claim5, 6: claim6, 10: claim10, 7: claim7, 8: claim8, 9: claim9}

def claim_figures(c: int, W: dict, out: Path, files: list) -> bool:
    """Claim ``c``'s figures (into ``out``, appended to ``files``) and printed numbers from the
    workspaces ``W`` (study name → ``Workspace``, the claim's studies that have data). False if
    its figure function failed (the error is printed; the other claims go on)."""
    if c == 1:
        glass_reference()
    if not W:
        return True
    try:
        CLAIM_FIGURES[c](with_roles(W), out, files)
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
