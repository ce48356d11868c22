"""A pre-populated Warp kernel cache for CUDA sm_90 (H100/H200), built on a machine without a GPU.

    python benchmarks/cuda_cache.py --scenes g2 [more] --out DIR [--arch 90] [--set KEY=VALUE ...]
                                    [--steps N] [--resume] [--ptx] [--keep-source] [--clean] [--verify]

On the GPU machine, ``WARP_CACHE_PATH=DIR`` (or ``wp.config.kernel_cache_dir = DIR`` before
``wp.init()``) then makes Warp load the kernel modules instead of compiling them (~80 s per fresh
GPU session). Warp resolves either setting to ``DIR/<warp version>`` (``warp._src.build.
init_kernel_cache``), and its CUDA JIT (``Module.load`` -> ``Module._compile``) skips compiling
when both ``<cache>/<id>/<id>.sm90.cubin`` (``.sm90.ptx`` where it picks PTX) and
``<cache>/<id>/<id>.meta`` exist, ``<id> = wp_<module name>_<first 7 hex of the module hash>``.

How the modules are found: each scene runs in its own fresh process (as ``warpfilm run SCENE``
would on the GPU: the module hash covers every live kernel of the Warp module, so what another
scene, a float64 variant or a later factory call adds to a module changes its hash), on the CPU,
for ``--steps`` steps, with ``Module.load`` wrapped: every time a module variant is loaded on the
CPU, the same module, in the same state, is compiled for ``sm_<arch>`` with the block_dim the
launch asked for (CUDA's, not the CPU's 1) into ``DIR/<version>/<id>/``. The CPU path differs
from the CUDA path where warpfilm branches on the device; the one branch that changes kernels
(``GelNetwork``'s ``layout``: "gather" on CUDA, "scatter" on the CPU) is forced to "gather" here,
and the slot layout to CUDA's (``WARPFILM_GEL_LAYOUT=columns``, unless set).
Every ``is_cuda``/``is_cpu`` branch of warpfilm/ and kernels/ is listed in the summary.

``--verify``: in a fresh process with ``WARP_CACHE_PATH=DIR`` (CPU objects redirected elsewhere
after ``wp.init()``), the scenes run again and, for each CUDA variant that would load, Warp's own
naming (``Module.get_module_identifier``, ``_get_compile_output_name``, ``_get_meta_name``) gives
the paths the JIT opens; each must exist, and ``Module._compile`` must answer "cached" (False).
Writes benchmarks/results/cuda_cache.json.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results" / "cuda_cache.json"


# ----------------------------------------------------------------------------- child process
def _install_hooks(on_cpu_load):
    """Wrap ``Module.load``: after each CPU load, call ``on_cpu_load(module, cuda_block_dim)``.
    The block_dim a launch asked for is taken from ``_resolve_launch_block_dim`` (on the CPU it
    resolves to 1; CUDA keeps the request, default 256, the module's ``block_dim`` option)."""
    import warp._src.context as ctx

    local = threading.local()
    resolve = ctx._resolve_launch_block_dim

    def _resolve(device, block_dim, **kw):
        # wp.launch resolves the request (None -> 256 on CUDA, 1 on the CPU), then Launch() resolves
        # the CPU's 1 again: a 1 is taken for that echo, not for a request (warpfilm asks for none)
        if getattr(device, "is_cpu", False) and block_dim is not None and int(block_dim) > 1:
            local.requested = int(block_dim)
        return resolve(device, block_dim, **kw)

    load = ctx.Module.load

    def _load(self, device, block_dim=None, *args, **kw):
        ex = load(self, device, block_dim, *args, **kw)
        dev = ctx.runtime.get_device(device)
        if dev.is_cpu and not args and not kw.get("binary_path"):
            bd = getattr(local, "requested", None) or self.options["block_dim"]
            local.requested = None
            on_cpu_load(self, bd)
        return ex

    ctx._resolve_launch_block_dim = _resolve
    ctx.Module.load = _load


def _force_gather():
    """CUDA's GelNetwork layout ("gather") on the CPU (warpfilm/terms/gel.py picks it by device)."""
    try:
        from warpfilm.terms import gel as tg
    except ImportError:
        return "warpfilm.terms.gel not importable"
    cls = getattr(tg, "GelNetwork", None)
    if cls is None or "layout" not in cls.__init__.__code__.co_varnames:
        return "GelNetwork(layout=...) not found: the CUDA gel layout is not forced"
    init = cls.__init__

    def __init__(self, model, capacity, layout=None, *a, **kw):
        init(self, model, capacity, "gather" if layout is None else layout, *a, **kw)

    cls.__init__ = __init__
    return "GelNetwork layout forced to 'gather' (the CUDA choice)"


def _duration(scene, sets, steps):
    from warpfilm.scene import load_scene

    probe = load_scene(scene, list(sets))
    dt = probe.params.numerics.time_step or None
    if dt is None:
        from warpfilm.model import stability_estimate

        dt = stability_estimate(probe.params, probe.effects).dt
    n = steps or 2 * probe.params.numerics.check_interval
    return n * dt, n


def _exercise(scene, sets, steps, phase, h5):
    """``warpfilm run SCENE`` into ``h5`` (phase "run") or ``warpfilm resume h5`` to twice the
    time (phase "resume"), on the CPU, in this process."""
    from warpfilm.cli import main as cli

    dur, n = _duration(scene, sets, steps)
    if phase == "resume":
        argv = ["resume", h5, "--device", "cpu", "--quiet", "--duration", repr(2 * dur)]
    else:
        argv = ["run", scene, "--device", "cpu", "--out", h5, "--overwrite", "--quiet", "--duration", repr(dur)]
        for s in sets:
            argv += ["--set", s]
    t = time.perf_counter()
    rc = cli(argv)
    if rc not in (0, None):
        raise SystemExit(f"warpfilm {' '.join(argv)}: exit status {rc}")
    return {"argv": argv, "rc": rc, "steps": n, "s": round(time.perf_counter() - t, 1)}


def _child(a):
    os.chdir(tempfile.gettempdir())  # the editable install, not the repository folder
    import warp as wp

    wp.init()
    import warpfilm  # noqa: F401 (its config settings: quiet, log level)
    import warpfilm.kernels  # noqa: F401

    arch, out = a.arch, Path(a.out)
    lock = threading.RLock()
    records, seen, errors = [], set(), []
    formats = [False, True] if a.ptx else [False]

    def variant_paths(m, bd):
        ident = m.get_module_identifier(block_dim=bd)
        names = {p: m._get_compile_output_name(None, arch, arch_suffix="", use_ptx=p, block_dim=bd) for p in formats}
        return ident, names, m._get_meta_name(block_dim=bd)

    def first_sight(m, bd):
        """The variant's (identifier, output names, meta name) the first time it loads, else None
        (call with ``lock`` held)."""
        m.get_module_hash(bd)
        ident, names, meta = variant_paths(m, bd)
        if (ident, bd) in seen:
            return None
        seen.add((ident, bd))
        return ident, names, meta

    if a.verify_child:
        cache = Path(wp.config.kernel_cache_dir)  # what WARP_CACHE_PATH resolved to: DIR/<version>
        tmp_cpu = tempfile.mkdtemp(prefix="wp_cpu_")
        import warp._src.build as wb

        wb.init_kernel_cache(tmp_cpu)  # CPU objects go elsewhere, DIR stays as built

        def on_load(m, bd):
            with lock:
                first = first_sight(m, bd)
                if first is None:
                    return
                ident, names, meta = first
                mdir = cache / ident  # Module.load: os.path.join(kernel_cache_dir, module_name_short)
                rec = {"module": m.name, "id": ident, "block_dim": bd, "dir": str(mdir),
                       "meta": (mdir / meta).is_file()}
                for p, name in names.items():
                    rec["ptx" if p else "cubin"] = (mdir / name).is_file()
                if rec["meta"] and rec["cubin"]:
                    # Warp's own decision on the load path: False = "binary and meta cached"
                    opts = m.resolved_options[bd]
                    rec["compile_skipped"] = not m._compile(None, str(mdir), names[False], arch, use_ptx=False,
                                                            options=opts)
                records.append(rec)
    else:
        def on_load(m, bd):
            with lock:
                first = first_sight(m, bd)
                if first is None:
                    return
                ident, names, meta = first
                mdir = out / wp.config.version / ident
                rec = {"module": m.name, "id": ident, "hash": m.get_module_hash(bd).hex(), "block_dim": bd,
                       "kernels": sorted({k.key for k in m._get_live_kernels()}), "s": 0.0}
                for p, name in names.items():
                    t = time.perf_counter()
                    try:
                        opts = m.resolved_options[bd]  # as Module.load passes them to _compile
                        m._compile(None, str(mdir), name, arch, use_ptx=p, options=opts)
                    except Exception as e:  # noqa: BLE001 (a module that fails: JIT on the device)
                        errors.append(f"{m.name} ({'ptx' if p else 'cubin'}): {type(e).__name__}: {e}"[:400])
                    rec["s"] += time.perf_counter() - t
                    f = mdir / name
                    rec["ptx_bytes" if p else "cubin_bytes"] = f.stat().st_size if f.is_file() else 0
                rec["meta_bytes"] = (mdir / meta).stat().st_size if (mdir / meta).is_file() else 0
                if not a.keep_source:
                    for src in mdir.glob("*.cu"):
                        src.unlink()
                records.append(rec)
                print(f"  {rec['id']:<58} {rec.get('cubin_bytes', 0) / 1024:8.0f} KiB {rec['s']:6.1f} s",
                      file=sys.stderr, flush=True)

    _install_hooks(on_load)
    if a.gather:  # the CUDA choices of warpfilm's device branches that touch kernels or arrays
        note = _force_gather()
        if "WARPFILM_GEL_LAYOUT" not in os.environ:  # slot-major rows (warpfilm/terms/gel.py slot_columns)
            os.environ["WARPFILM_GEL_LAYOUT"] = "columns"
        note += f"; WARPFILM_GEL_LAYOUT={os.environ['WARPFILM_GEL_LAYOUT']}"
    else:
        note = "device layouts left to the CPU (scatter, rows)"
    run = _exercise(a.scene, a.set or [], a.steps, a.phase, a.h5)
    res = {"scene": a.scene + (" (resume)" if a.phase == "resume" else ""), "runs": [run], "records": records,
           "errors": errors, "gather": note, "kernel_cache_dir": str(wp.config.kernel_cache_dir)}
    if a.verify_child:
        res["cache_dir"] = str(cache)
    Path(a.json).write_text(json.dumps(res))


# ----------------------------------------------------------------------------- parent process
def _spawn(a, scene, verify, jpath, phase, h5):
    cmd = [sys.executable, str(Path(__file__).resolve()), "--_child", scene, "--out", str(a.out),
           "--arch", str(a.arch), "--json", jpath, "--phase", phase, "--h5", h5]
    for s in a.set or []:
        cmd += ["--set", s]
    cmd += ["--steps", str(a.steps)] if a.steps else []
    cmd += ["--ptx"] if a.ptx else []
    cmd += ["--keep-source"] if a.keep_source else []
    cmd += [] if a.gather else ["--no-gather"]
    cmd += ["--verify-child"] if verify else []
    env = dict(os.environ)
    env.pop("WARP_CACHE_PATH", None)
    if verify:
        env["WARP_CACHE_PATH"] = str(a.out)
    t = time.perf_counter()
    r = subprocess.run(cmd, env=env, cwd=tempfile.gettempdir())
    if r.returncode:
        raise SystemExit(f"{'verify' if verify else 'build'} of {scene} failed (rc {r.returncode})")
    res = json.loads(Path(jpath).read_text())
    res["process_s"] = time.perf_counter() - t
    return res


def _device_branches():
    """warpfilm's device branches (lines naming is_cuda / is_cpu) in warpfilm/ and kernels/."""
    out = []
    for base in ("warpfilm", "kernels"):
        for f in sorted((ROOT / base).rglob("*.py")):
            for i, line in enumerate(f.read_text().splitlines(), 1):
                if re.search(r"\.is_cuda\b|\.is_cpu\b|is_cuda_available", line) and not line.lstrip().startswith("#"):
                    out.append(f"{f.relative_to(ROOT)}:{i}: {line.strip()[:140]}")
    return out


def _sources_digest() -> str:
    """sha256 of warpfilm/ and kernels/ sources (the module hashes follow them: a change between
    this build and the device run makes the changed modules miss)."""
    import hashlib

    h = hashlib.sha256()
    for base in ("warpfilm", "kernels"):
        for f in sorted((ROOT / base).rglob("*.py")):
            h.update(str(f.relative_to(ROOT)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]


def _tar_xz(folder: Path) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp) / "cache.tar.xz"
        subprocess.run(["tar", "cJf", str(t), "-C", str(folder), "."], check=True)
        return t.stat().st_size


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=["g2"], help="scene names or TOML files (one process each)")
    ap.add_argument("--out", type=Path, required=True, help="the cache folder (WARP_CACHE_PATH on the device)")
    ap.add_argument("--arch", type=int, default=90)
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", help="scene overrides, as for warpfilm run")
    ap.add_argument("--steps", type=int, default=0, help="steps to run (default: two check intervals)")
    ap.add_argument("--resume", action="store_true", help="also `warpfilm resume` the run (a fresh process)")
    ap.add_argument("--ptx", action="store_true", help="also emit .sm<arch>.ptx (used when driver >= toolkit)")
    ap.add_argument("--keep-source", action="store_true", help="keep the generated .cu files")
    ap.add_argument("--no-gather", dest="gather", action="store_false",
                    help="leave the CPU's gel layouts (default: CUDA's gather + slot columns)")
    ap.add_argument("--verify", action="store_true", help="re-run with WARP_CACHE_PATH=OUT and check every path")
    ap.add_argument("--clean", action="store_true", help="empty OUT first (else earlier modules stay in it)")
    ap.add_argument("--json", default=str(RESULTS))
    ap.add_argument("--_child", dest="scene", help=argparse.SUPPRESS)
    ap.add_argument("--verify-child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--phase", default="run", help=argparse.SUPPRESS)
    ap.add_argument("--h5", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    a.out = a.out.resolve()
    if a.scene:
        return _child(a)

    import warp as wp

    wp.config.quiet = True
    wp.init()
    import warp._src.context as ctx

    rt = ctx.runtime
    if a.clean and a.out.exists():
        import shutil

        shutil.rmtree(a.out)
    t0 = time.perf_counter()
    digest0 = _sources_digest()
    builds, verifies = [], []
    with tempfile.TemporaryDirectory() as tmp:
        phases = ("run", "resume") if a.resume else ("run",)
        for k, scene in enumerate(a.scenes):
            for ph in phases:  # each in a fresh process, as on the device
                print(f"{scene} ({ph}): on the CPU, compiling each loaded module for sm_{a.arch}", flush=True)
                builds.append(_spawn(a, scene, False, f"{tmp}/b{k}{ph}.json", ph, f"{tmp}/b{k}.h5"))
        build_s = time.perf_counter() - t0
        digest1 = _sources_digest()
        if a.verify:
            for k, scene in enumerate(a.scenes):
                for ph in phases:
                    print(f"{scene} ({ph}): verifying in a fresh process with WARP_CACHE_PATH={a.out}", flush=True)
                    verifies.append(_spawn(a, scene, True, f"{tmp}/v{k}{ph}.json", ph, f"{tmp}/v{k}.h5"))

    mods = {}
    for b in builds:
        for r in b["records"]:
            mods.setdefault(r["id"], dict(r, scenes=[]))["scenes"].append(b["scene"])
    rows = sorted(mods.values(), key=lambda r: r["id"])
    print(f"\n{'module':<46} {'hash':<8} {'cubin KiB':>9} {'ptx KiB':>8} {'s':>6}  scenes")
    for r in rows:
        print(f"{r['module']:<46} {r['hash'][:7]:<8} {r.get('cubin_bytes', 0) / 1024:9.0f} "
              f"{r.get('ptx_bytes', 0) / 1024:8.0f} {r['s']:6.1f}  {' '.join(r['scenes'])}")
    total = sum(f.stat().st_size for f in a.out.rglob("*") if f.is_file())
    txz = _tar_xz(a.out)
    errors = [e for b in builds for e in b["errors"]]
    compile_s = sum(r["s"] for r in rows)
    print(f"\n{len(rows)} module variants, compile {compile_s:.0f} s; folder {total / 2**20:.2f} MiB, "
          f"tar cJf {txz / 2**20:.2f} MiB; {len(errors)} errors")
    for e in errors:
        print("  ERROR", e)

    digest2 = _sources_digest()
    if len({digest0, digest1, digest2}) > 1:
        print(f"WARNING: warpfilm/ or kernels/ changed during the build/verify ({digest0} {digest1} {digest2}): "
              "rebuild from a quiet tree", flush=True)
    verdict = None
    if a.verify:
        vrec = [dict(r, scene=v["scene"]) for v in verifies for r in v["records"]]
        fmt = "ptx" if a.ptx else "cubin"
        miss = [r for r in vrec if not (r["meta"] and r["cubin"] and r.get(fmt, True) and r.get("compile_skipped"))]
        verdict = {"cache_dir_seen": sorted({v["cache_dir"] for v in verifies}), "variants": len(vrec),
                   "missing": miss, "ok": not miss and bool(vrec)}
        print(f"verify: WARP_CACHE_PATH={a.out} -> {verdict['cache_dir_seen']}; {len(vrec)} CUDA variants looked up, "
              f"{len(miss)} missing -> {'OK' if verdict['ok'] else 'FAIL'}")
        for r in miss:
            print(f"  MISS ({r['scene']}) {r['dir']}: meta {r['meta']}, cubin {r['cubin']}")

    summary = {
        "command": "python benchmarks/cuda_cache.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "warp": wp.config.version, "toolkit": list(rt.toolkit_version or ()), "arch": a.arch,
        "layout": f"{a.out}/{wp.config.version}/<id>/<id>.sm{a.arch}.cubin + <id>.meta",
        "scenes": a.scenes, "set": a.set or [], "steps": a.steps or "2 check intervals", "resume": a.resume,
        "modules": rows, "module_count": len(rows), "compile_s": round(compile_s, 1),
        "process_s": round(build_s, 1), "folder_bytes": total, "tar_xz_bytes": txz, "errors": errors,
        "gather": sorted({b["gather"] for b in builds}), "runs": [r for b in builds for r in b["runs"]],
        "device_branches": _device_branches(), "verify": verdict,
        "sources_digest": {"build_start": digest0, "build_end": digest1, "verify_end": digest2},
    }
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {a.json}")
    return 1 if errors or (verdict is not None and not verdict["ok"]) else 0


if __name__ == "__main__":
    raise SystemExit(main())
