"""Bit-identical frames across a code change: run three short scenes on the CPU, then compare
every dataset of two sets of run files exactly (h5py + numpy, NaNs equal where both are NaN).

    python benchmarks/frames_identical.py run DIR        # with the code to test (e.g. PYTHONPATH=checkout)
    python benchmarks/frames_identical.py compare A B [--out JSON --label-a REV --label-b REV]
                                                         # exit 1 on any difference

Scenes: ``colony`` to 64 cells (cell contact, substrate, noise, growth, stress), ``g2-small`` for
1800 s with stress, the gel in every frame and a seed void of 1.5 µm so that the cell presses on
the gel from the start (gel network, gel on glass, cell–gel contact and adhesion, their
virials), ``lateral-compression-small`` the same with the ramp moved to t = 300 s (the
compression control), ``patterned-gel-small`` for 1200 s (the patterned stiffness), and each of
the four as a 3-world batch (seeds 1, 2, 3; ``batch-NAME-wK.h5``: the worlds path). Every dataset (frames, gel, network, checkpoints) and every attribute
of the run files must be equal bit for bit.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

RUNS = {
    "colony": ["colony", "--set", "run.stop_count=64"],
    "g2-small": ["g2-small", "--duration", "1800", "--set", "run.frame_interval=360", "--set", "run.gel_every=1",
                 "--set", "gel.void_radius=1.5",
                 "--set", 'effects=["cell_contact", "growth", "substrate", "noise", "gel", "gel_substrate", '
                          '"cell_gel", "cell_gel_adhesion", "stress"]'],
    "lateral-compression-small": ["lateral-compression-small", "--duration", "1200", "--set", "run.frame_interval=240",
                                  "--set", "run.gel_every=1", "--set", "gel.void_radius=1.5",
                                  "--set", "compression.start=300", "--set", "compression.ramp=600"],
    "patterned-gel-small": ["patterned-gel-small", "--duration", "1200", "--set", "run.frame_interval=240",
                            "--set", "run.gel_every=1", "--set", "gel.void_radius=1.5"],
}
BATCH_SEEDS = (1, 2, 3)

_BATCH = """
import sys, warpfilm
from warpfilm.scene import load_scene
name, out, duration, *sets = sys.argv[1:]
scenes = [load_scene(name, [*sets, f"dynamics.seed={{s}}"]) for s in {seeds}]
for s in scenes:
    if duration != "-":
        s.run["duration"] = float(duration)
outs = [f"{{out}}-w{{k}}.h5" for k in range(len(scenes))]
import warpfilm.worlds as worlds
if hasattr(worlds, "run_batch"):  # the code before "a run is a batch of one" (issue 25)
    worlds.run_batch(scenes, outs, device="cpu", overwrite=True)
else:
    from warpfilm.runner import start
    start(scenes, outs, device="cpu", overwrite=True, progress=False)
"""


def _batch_args(args):
    """(duration or '-', the --set overrides) of a RUNS entry."""
    duration, sets, it = "-", [], iter(args[1:])
    for a in it:
        if a == "--duration":
            duration = next(it)
        elif a == "--set":
            sets.append(next(it))
    return duration, sets


def names():
    return [*RUNS, *(f"batch-{n}-w{k}" for n in RUNS for k in range(len(BATCH_SEEDS)))]


def run(out: Path, only=None):
    out.mkdir(parents=True, exist_ok=True)
    for name, args in RUNS.items() if only in (None, "single") else ():
        cmd = [sys.executable, "-m", "warpfilm", "run", *args, "--device", "cpu", "--quiet", "--overwrite",
               "--out", str(out / f"{name}.h5")]
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, check=True)
    code = _BATCH.format(seeds=BATCH_SEEDS)
    for name, args in RUNS.items() if only in (None, "batch") else ():
        duration, sets = _batch_args(args)
        cmd = [sys.executable, "-c", code, args[0], str(out / f"batch-{name}"), duration, *sets]
        print(f"batch of {len(BATCH_SEEDS)} worlds: {name}", flush=True)
        subprocess.run(cmd, check=True)


def compare_files(a: Path, b: Path) -> list[str]:
    diffs, n = [], [0]
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        def visit(name, obj):
            if name not in fb:
                diffs.append(f"{name}: only in {a}")
                return
            other = fb[name]
            for k, v in obj.attrs.items():
                w = other.attrs.get(k)
                if not np.array_equal(np.asarray(v), np.asarray(w)):
                    diffs.append(f"{name} attribute {k}: {v!r} != {w!r}")
            for k in other.attrs:
                if k not in obj.attrs:
                    diffs.append(f"{name} attribute {k}: only in {b}")
            if isinstance(obj, h5py.Dataset):
                x, y = obj[()], other[()]
                n[0] += 1
                same = (x.shape == y.shape and x.dtype == y.dtype
                        and (np.array_equal(x, y, equal_nan=True) if x.dtype.kind in "fc" else np.array_equal(x, y)))
                if not same:
                    diffs.append(f"{name}: differs (shape {x.shape}/{y.shape}, dtype {x.dtype}/{y.dtype})")

        for k in set(fa.attrs) | set(fb.attrs):  # the root's attributes (parameters, scene, ...)
            if k not in fa.attrs or k not in fb.attrs or not np.array_equal(np.asarray(fa.attrs[k]), np.asarray(fb.attrs[k])):
                diffs.append(f"/ attribute {k} differs")
        fa.visititems(visit)
        fb.visititems(lambda name, obj: diffs.append(f"{name}: only in {b}") if name not in fa else None)
    print(f"{a.name}: {n[0]} datasets compared, {len(diffs)} differences")
    return n[0], diffs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("dir", type=Path)
    r.add_argument("--only", choices=("single", "batch"), default=None, help="only the single runs or the batches")
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    c.add_argument("--out", type=Path, default=None, help="write the result as JSON")
    c.add_argument("--label-a", default="", help="what A ran (e.g. a commit)")
    c.add_argument("--label-b", default="", help="what B ran")
    args = ap.parse_args(argv)
    if args.cmd == "run":
        run(args.dir, args.only)
        return 0
    bad, rows = [], {}
    for name in names():
        n, d = compare_files(args.a / f"{name}.h5", args.b / f"{name}.h5")
        base = name.split("-w")[0].removeprefix("batch-") if name.startswith("batch-") else name
        what = ("warpfilm run " + " ".join(RUNS[base]) + " --device cpu" if name == base else
                f"a {len(BATCH_SEEDS)}-world batch of: warpfilm run " + " ".join(RUNS[base]))
        rows[name] = {"command": what, "datasets": n, "differences": d}
        bad += d
    for d in bad:
        print("  " + d)
    print("bit-identical" if not bad else f"{len(bad)} differences")
    if args.out is not None:
        import json

        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"a": args.label_a, "b": args.label_b, "bit_identical": not bad, "runs": rows},
                                       indent=1))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
