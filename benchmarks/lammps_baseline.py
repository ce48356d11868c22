"""Side-by-side baseline: the same gel network stepped by warpfilm and by real LAMMPS, on
the same machine, in the same process: by default one thread each; ``--omp N`` runs LAMMPS
with N OpenMP threads (``-sf omp -pk omp N``) and ``--device cuda:0`` warpfilm on the GPU
(issue 16: all CPU cores of the GPU machine against its GPU).

The network is built once by warpfilm (particles, bonds, rest lengths, angles, rest angles).
LAMMPS gets exactly those particles and topology: ``bond_style harmonic`` with K = k_r/2
(rest lengths quantised into 256 types; max error printed), ``angle_style cosine/squared``
with K = k_ζ/(2 sin²ζ₀) — the same energy as warpfilm's angle measure (rest angles quantised
into 256 types), Stokes drag by ``fix viscous`` with warpfilm's numerical drag and mass,
``fix nve`` (velocity Verlet), ``pair_style zero`` (no non-bonded forces, as in the network).
The integrators differ (warpfilm: linearly implicit heavy ball), the force work per step is
the same: the ratio is cost per step of the same network. LAMMPS is the PyPI ``lammps``
wheel (``pip install "lammps[mpi]"``; its libmpi.so.12 must be loadable: this script loads it from the
mpich wheel's lib folder).

    python benchmarks/lammps_baseline.py [--sizes 1e4 1e5] [--steps 200] [--device cuda:0]
        [--precision float32] [--omp N] [--out benchmarks/results/lammps_baseline.json]

libmpi.so.12 (the mpich wheel's) is looked for under sys.prefix/lib and, for wheels unpacked
into a folder on sys.path (gpu_session.sh), under each entry's lib/ and *.data/data/lib/; or
give it as LAMMPS_LIBMPI.
"""
import argparse
import ctypes
import glob
import json
import math
import os
import platform
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np
import warp as wp

import warpfilm as wf
from warpfilm.gel import ANGLE_SLOTS, Gel
from warpfilm.kernels.gel_network import ANG_PACK

ROOT = Path(__file__).resolve().parent.parent


def lammps(omp: int = 0):
    libs = [os.environ["LAMMPS_LIBMPI"]] if os.environ.get("LAMMPS_LIBMPI") else []
    for root in [sys.prefix] + [p for p in sys.path if p and os.path.isdir(p)]:
        libs += glob.glob(os.path.join(root, "lib", "libmpi.so.12*"))
        libs += glob.glob(os.path.join(root, "*.data", "data", "lib", "libmpi.so.12*"))
    if libs:
        ctypes.CDLL(libs[0], mode=ctypes.RTLD_GLOBAL)
    import lammps as lmp

    args = ["-log", "none", "-screen", "none", "-nocite"]
    if omp > 0:
        os.environ["OMP_NUM_THREADS"] = str(omp)
        args += ["-sf", "omp", "-pk", "omp", str(omp)]
    return lmp.lammps(cmdargs=args)


def build(n, device="cpu", precision="float64"):
    a = 1.15
    side = (n / (2.0 / a**3)) ** (1 / 3)
    p = wf.Parameters(gel=wf.GelParams(void_radius=0.0, anchor_width=0.0), numerics=wf.NumericsParams(precision=precision))
    model = wf.Model(p, effects=["gel"], box=wf.Box((0, 0, 0), (side, side, side)), device=device)
    return model, Gel.build(model)


def topology(gel):
    x = gel.x_ref.numpy().astype(np.float64)
    bj, bl, bn = gel.bond_j.numpy(), gel.bond_l0.numpy().astype(np.float64), gel.bond_n.numpy()
    ii, ss = np.nonzero(np.arange(bj.shape[1])[None, :] < bn[:, None])
    jj = bj[ii, ss]
    keep = ii < jj
    bonds = np.c_[ii[keep], jj[keep]]
    l0 = bl[ii, ss][keep]
    ab, c0, an = gel.ang_ab.numpy(), gel.ang_c0.numpy().astype(np.float64), gel.ang_n.numpy()
    vi, sa = np.nonzero(np.arange(ANGLE_SLOTS)[None, :] < an[:, None])
    code = ab[vi, sa]
    angles = np.c_[bj[vi, code // ANG_PACK], vi, bj[vi, code % ANG_PACK]]
    return x, bonds, l0, angles, c0[vi, sa]


def quantise(v, ntypes):
    edges = np.linspace(v.min(), v.max() + 1e-12, ntypes + 1)
    t = np.clip(np.digitize(v, edges) - 1, 0, ntypes - 1)
    centres = np.array([v[t == k].mean() if np.any(t == k) else 0.5 * (edges[k] + edges[k + 1]) for k in range(ntypes)])
    return t, centres, float(np.max(np.abs(centres[t] - v)))


def run_lammps(gel, steps, tmp, omp=0):
    x, bonds, l0, angles, c0 = topology(gel)
    nt = 256
    bt, bcent, berr = quantise(l0, nt)
    at, acent, aerr = quantise(np.degrees(np.arccos(np.clip(c0, -1, 1))), nt)
    lo, hi = x.min(0) - 2.0, x.max(0) + 2.0
    data = Path(tmp) / "gel.data"
    with open(data, "w") as f:
        f.write(f"warpfilm gel\n\n{len(x)} atoms\n{len(bonds)} bonds\n{len(angles)} angles\n1 atom types\n"
                f"{nt} bond types\n{nt} angle types\n\n")
        for k, ax in enumerate("xyz"):
            f.write(f"{lo[k]} {hi[k]} {ax}lo {ax}hi\n")
        f.write(f"\nMasses\n\n1 {gel.mass}\n\nAtoms # angle\n\n")
        np.savetxt(f, np.c_[np.arange(1, len(x) + 1), np.ones(len(x)), np.ones(len(x)), x], fmt="%d %d %d %.9g %.9g %.9g")
        f.write("\nBonds\n\n")
        np.savetxt(f, np.c_[np.arange(1, len(bonds) + 1), bt + 1, bonds + 1], fmt="%d")
        f.write("\nAngles\n\n")
        np.savetxt(f, np.c_[np.arange(1, len(angles) + 1), at + 1, angles + 1], fmt="%d")
    L = lammps(omp)
    L.commands_string(f"""
units lj
atom_style angle
boundary f f f
read_data {data}
pair_style zero 1.0
pair_coeff * *
bond_style harmonic
angle_style cosine/squared
comm_modify cutoff 4.0
neighbor 0.3 bin
neigh_modify delay 0 every 1000 check no
timestep {gel.model.dt}
fix 1 all nve
fix 2 all viscous {gel.drag}
thermo 0
""")
    for k in range(nt):
        L.command(f"bond_coeff {k + 1} {0.5 * gel.k_unit} {bcent[k]}")
        s2 = max(math.sin(math.radians(acent[k])) ** 2, 1e-3)
        L.command(f"angle_coeff {k + 1} {gel.k_angle / (2 * s2)} {acent[k]}")
    L.command("run 5")
    t0 = time.perf_counter()
    L.command(f"run {steps}")
    wall = time.perf_counter() - t0
    pe = L.get_thermo("pe")
    L.close()
    return {"wall_s": wall, "bonds": len(bonds), "angles": len(angles), "max_rest_length_error_um": berr,
            "max_rest_angle_error_deg": aerr, "final_pe": pe}


def run_warpfilm(model, gel, steps):
    sim = wf.Simulation(model, capacity=2)
    sim.step(5)
    wp.synchronize_device(model.device)
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(model.device)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e4, 1e5])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--device", default="cpu", help="warpfilm's device")
    ap.add_argument("--precision", default="float64", help="warpfilm's precision (LAMMPS: double)")
    ap.add_argument("--omp", type=int, default=0, help="LAMMPS OpenMP threads (0: the plain one-thread styles)")
    ap.add_argument("--out", default="benchmarks/results/lammps_baseline.json")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in a.sizes:
            model, gel = build(int(n), a.device, a.precision)
            w = run_warpfilm(model, gel, a.steps)
            lmp = run_lammps(gel, a.steps, tmp, a.omp)
            rows.append({"particles": gel.count, "steps": a.steps, "warpfilm_s": w, "lammps_s": lmp["wall_s"],
                         "warpfilm_particle_steps_per_s": gel.count * a.steps / w,
                         "lammps_particle_steps_per_s": gel.count * a.steps / lmp["wall_s"],
                         "lammps_over_warpfilm": lmp["wall_s"] / w, **{k: v for k, v in lmp.items() if k != "wall_s"}})
    name = platform.processor() or platform.machine()
    dev = wp.get_device(a.device)
    wname = dev.name if dev.is_cuda else "CPU, one thread"
    print(f"warpfilm on {a.device} ({wname}, {a.precision}); LAMMPS on the CPU ({name}, {os.cpu_count()} cores), "
          f"{a.omp if a.omp else 1} thread(s){' (OPENMP styles)' if a.omp else ''}, double; {date.today()}")
    print(f"{'particles':>10} {'bonds':>9} {'angles':>9} {'warpfilm p-s/s':>15} {'LAMMPS p-s/s':>13} {'LAMMPS/warpfilm':>16}")
    for r in rows:
        print(f"{r['particles']:10d} {r['bonds']:9d} {r['angles']:9d} {r['warpfilm_particle_steps_per_s']:15.3g} "
              f"{r['lammps_particle_steps_per_s']:13.3g} {r['lammps_over_warpfilm']:16.2f}")
    print("rest-value quantisation in LAMMPS: max " + ", ".join(
        f"{r['max_rest_length_error_um']:.2g} um / {r['max_rest_angle_error_deg']:.2g} deg" for r in rows))
    out = ROOT / a.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"device": a.device, "warpfilm_device_name": wname, "precision": a.precision,
                               "lammps_threads": a.omp if a.omp else 1, "cpu": name, "cpu_cores": os.cpu_count(),
                               "date": str(date.today()), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
