"""The package is a stack: no import cycles (module-level and function-level imports alike), the
kernels import nothing of the library, and the library has at most ``MAX_FLOORS`` floors
(benchmarks/import_graph.py)."""
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

import import_graph as ig  # noqa: E402


def test_no_import_cycles():
    g = ig.graph(ROOT)
    assert ig.cycles(g) == []
    assert ig.cycles(ig.floors_graph(g)) == []


def test_the_library_has_at_most_max_floors():
    chain = ig.longest_chain(ig.floors_graph(ig.graph(ROOT)))
    assert len(chain) <= ig.MAX_FLOORS, " -> ".join(chain)


def test_kernels_import_nothing_of_the_library():
    for p in sorted((ROOT / "kernels").glob("*.py")):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                assert not node.module.startswith("warpfilm"), (p.name, node.module)
            if isinstance(node, ast.ImportFrom) and node.level >= 2:
                raise AssertionError(f"{p.name}: imports above kernels/ ({'.' * node.level}{node.module or ''})")
            if isinstance(node, ast.Import):
                assert not any(a.name.startswith("warpfilm") for a in node.names), p.name


def test_the_checker_finds_a_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert ig.cycles(g) == [["a", "b", "c"]]
    assert len(ig.longest_chain({"a": {"b"}, "b": {"c"}, "c": set()})) == 3


def test_every_kernel_module_skips_the_backward_pass():
    """No kernel needs gradients: every module under kernels/ is listed in ``MODULES`` and
    compiles without its adjoint (about half the compile time)."""
    from pathlib import Path

    import warp as wp

    import warpfilm.kernels as kernels

    names = sorted(p.stem for p in Path(kernels.__file__).parent.glob("*.py") if p.stem != "__init__")
    assert sorted(kernels.MODULES) == names
    for name in names:
        assert wp.get_module(f"warpfilm.kernels.{name}").options["enable_backward"] is False, name
