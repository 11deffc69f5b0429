"""Code-health limits: module and function sizes, and no import cycles in the package.

A module of ``src/`` stays under 700 lines and a function of ``src/`` or ``bench/`` under
120, so a reader sees one concept at a time; the package's import graph (function-level
imports included) has no cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
MAX_MODULE_LINES = 700
MAX_FUNCTION_LINES = 120


def python_files(*dirs: str) -> list[Path]:
    return sorted(p for d in dirs for p in (ROOT / d).rglob("*.py"))


def module_name(path: Path, src: Path = SRC) -> str:
    parts = list(path.relative_to(src).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(path: Path, modules: set[str], src: Path = SRC) -> set[str]:
    """The package modules ``path`` imports, anywhere in it (relative imports resolved)."""
    name = module_name(path, src)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            targets = [base, *(f"{base}.{a.name}" for a in node.names)]
        else:
            continue
        found |= {t for t in targets if t in modules and t != name}
    return found


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_modules_are_short():
    long = {
        str(p.relative_to(ROOT)): n
        for p in python_files("src")
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES
    }
    assert not long, f"modules over {MAX_MODULE_LINES} lines: {long}"


def test_functions_are_short():
    long = {}
    for p in python_files("src", "bench"):
        for f in ast.walk(ast.parse(p.read_text())):
            if isinstance(f, ast.FunctionDef | ast.AsyncFunctionDef):
                n = f.end_lineno - f.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long[f"{p.relative_to(ROOT)}:{f.lineno} {f.name}"] = n
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"


def test_no_import_cycle():
    files = {module_name(p): p for p in python_files("src")}
    graph = {m: imported(p, set(files)) for m, p in files.items()}
    assert not cycles(graph)


def test_the_cycle_check_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert not cycles({"a": {"b"}, "b": set()})


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("from nlsysid.simulate import simulate", {"nlsysid.simulate"}),
        ("def f():\n    from . import simulate", {"nlsysid.simulate"}),
        ("import nlsysid.data", {"nlsysid.data"}),
    ],
)
def test_imports_are_found_at_any_level(tmp_path, source, expected):
    pkg = tmp_path / "src" / "nlsysid"
    pkg.mkdir(parents=True)
    mod = pkg / "mod.py"
    mod.write_text(source)
    modules = {"nlsysid.simulate", "nlsysid.data", "nlsysid.mod"}
    assert imported(mod, modules, tmp_path / "src") == expected
