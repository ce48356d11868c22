"""The README's evaluation example runs and prints what the README says."""
import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_force_example():
    text = README.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    code = next(b for b in blocks if "evaluate_cell_contact" in b)
    expected = re.search(r"prints\n\n```\n(.*?)```", text, re.S).group(1)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(code, "README", "exec"), {})
    assert buf.getvalue() == expected


def test_readme_cell_gel_example():
    text = README.read_text()
    code = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "evaluate_cell_gel" in b)
    expected = re.search(r"prints \(Hertz[^\n]*\n\n```\n(.*?)```", text, re.S).group(1)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(code, "README", "exec"), {})
    assert buf.getvalue() == expected


def test_readme_first_lines_are_the_two_commands():
    lines = README.read_text().splitlines()
    assert "warpfilm run" in lines[3] and "pytest" in lines[4]
    ci = (README.parent / ".ci" / "run").read_text()
    assert lines[4].split("#")[0].strip() in ci
