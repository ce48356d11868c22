"""Import graph of the ``warpfilm`` package (module-level and function-level imports alike),
read with ``ast``: each module's internal imports, and the longest import chain.

    python benchmarks/import_graph.py [ROOT] [--exclude PREFIX ...]   # ROOT: a checkout (default: this one)

Nodes are the modules of ``warpfilm/`` (``warpfilm.kernels`` and the old top-level
``kernels`` counted as one node ``kernels``). Depth = modules on the longest chain.

``--floors``: the package's floors, as a newcomer counts them: each subpackage
(``warpfilm.study``, ``warpfilm.terms``) one node, the entry point ``warpfilm.__main__`` and the
kernels (their own tree below the library, which imports nothing of it) left out; the longest
chain is then the number of floors of the library. ``tests/test_import_graph.py`` holds both
graphs to 0 cycles and the floors to at most ``MAX_FLOORS``.
"""
from __future__ import annotations

import ast
import sys
from functools import cache
from pathlib import Path


def modules(root: Path) -> dict[str, Path]:
    out = {}
    for p in sorted((root / "warpfilm").rglob("*.py")):
        rel = p.relative_to(root).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _node(name: str) -> str:
    for pre in ("warpfilm.kernels", "kernels"):
        if name == pre or name.startswith(pre + "."):
            return "kernels"
    return name


def graph(root: Path) -> dict[str, set[str]]:
    mods = modules(root)
    g: dict[str, set[str]] = {}
    for name, path in mods.items():
        pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
            else:
                continue
            for t in targets:
                while t and t not in mods and not _node(t) == "kernels":
                    t = t.rsplit(".", 1)[0] if "." in t else ""
                if t and _node(t) != _node(name):
                    deps.add(_node(t))
        g.setdefault(_node(name), set()).update(deps)
    g.setdefault("kernels", set())
    for d in [d for deps in g.values() for d in deps]:
        g.setdefault(d, set())
    # a package's __init__ re-exports: its edges count, but not the edge module -> its own package
    for name in g:
        g[name] = {d for d in g[name] if not (name.startswith(d + "."))}
    return g


# 8 since issue 38: `warpfilm reproduce` (cli → reproduce → study → runner → io → model → terms →
# params) runs the studies of the claims, so it sits one floor above the study runner by design
MAX_FLOORS = 8


def floors_graph(g: dict[str, set[str]]) -> dict[str, set[str]]:
    """``g`` with every subpackage one node (``warpfilm.study.point`` → ``warpfilm.study``), edges
    inside a subpackage dropped, and ``warpfilm.__main__`` and ``kernels`` left out."""
    def top(n: str) -> str:
        parts = n.split(".")
        return ".".join(parts[:2]) if parts[0] == "warpfilm" else n

    out: dict[str, set[str]] = {}
    for n, deps in g.items():
        if n in ("warpfilm.__main__", "kernels"):
            continue
        out.setdefault(top(n), set()).update(top(d) for d in deps if d != "kernels")
    for n in out:
        out[n].discard(n)
    return out


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles of ``g`` (each as a list of modules, one per strongly connected part
    of more than one module; a module importing itself does not count)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(g.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def longest_chain(g: dict[str, set[str]]) -> list[str]:
    @cache
    def chain(n: str, stack: frozenset = frozenset()) -> tuple:
        best = ()
        for d in sorted(g[n]):
            if d in stack:  # a cycle (lazy imports): not followed
                continue
            c = chain(d, stack | {n})
            if len(c) > len(best):
                best = c
        return (n,) + best

    return max((list(chain(n)) for n in g), key=len)


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("root", nargs="?", default=str(Path(__file__).resolve().parent.parent))
    ap.add_argument("--exclude", nargs="*", default=[], help="leave out modules with these name prefixes")
    ap.add_argument("--floors", action="store_true", help="subpackages as one node, no entry point, no kernels")
    a = ap.parse_args(argv)
    g = graph(Path(a.root))
    if a.floors:
        g = floors_graph(g)
    drop = {n for n in g if any(n == p or n.startswith(p + ".") for p in a.exclude)}
    g = {n: {d for d in deps if d not in drop} for n, deps in g.items() if n not in drop}
    for n in sorted(g):
        print(f"{n:32s} -> {', '.join(sorted(g[n])) or '-'}")
    c = longest_chain(g)
    cyc = cycles(g)
    print(f"\nlongest chain ({len(c)} levels): {' -> '.join(c)}")
    print(f"cycles: {len(cyc)}" + "".join(f"\n  {' <-> '.join(x)}" for x in cyc))
    if a.floors:
        fl = floors(g)
        for k in sorted(set(fl.values())):
            print(f"floor {k}: {', '.join(sorted(n for n, v in fl.items() if v == k))}")
    return 0


def floors(g: dict[str, set[str]]) -> dict[str, int]:
    """Each module's floor: 1 + the highest floor of what it imports (1 for a leaf)."""
    memo: dict[str, int] = {}

    def f(n, seen=frozenset()):
        if n not in memo:
            memo[n] = 1 + max((f(d, seen | {n}) for d in g.get(n, ()) if d not in seen), default=0)
        return memo[n]

    return {n: f(n) for n in g}


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
