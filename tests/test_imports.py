"""The package's structure: no import cycles (lazy imports included), no module over 500 lines.

Every ``import`` and ``from ... import`` of a stance module anywhere in a file counts (at the
top, inside functions, under ``TYPE_CHECKING``): a lazy import only hides a cycle until the
day someone moves it. Importing ``stance.a.b`` also runs ``stance.a``'s ``__init__``, so it
is an edge to both.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "stance"
MAX_LINES = 500


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _with_parents(name: str, known: dict[str, Path]) -> set[str]:
    """The module and the packages above it that are stance modules (not ``stance`` itself)."""
    parts = name.split(".")
    out = {".".join(parts[:i]) for i in range(2, len(parts) + 1)}
    return {m for m in out if m in known}


def import_graph(known: dict[str, Path] | None = None) -> dict[str, set[str]]:
    """module -> the stance modules it imports (see the module docstring)."""
    known = known or _modules()
    graph: dict[str, set[str]] = {}
    for name, path in known.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        is_pkg = path.name == "__init__.py"
        edges: set[str] = set()
        for node in ast.walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # relative: resolve against this module's package
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[: len(base) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
            for t in targets:
                if t == "stance" or t.startswith("stance."):
                    edges |= _with_parents(t, known)
        edges.discard(name)
        graph[name] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    found = cycles(import_graph())
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def test_the_cycle_detector_finds_a_cycle(tmp_path):
    """The check itself can fail: two modules that import each other, lazily, are found."""
    pkg = tmp_path / "stance"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from stance import b\n")
    (pkg / "b.py").write_text("from stance.a import f\n")
    (pkg / "c.py").write_text("import stance.a\n")
    known = {
        "stance": pkg / "__init__.py",
        "stance.a": pkg / "a.py",
        "stance.b": pkg / "b.py",
        "stance.c": pkg / "c.py",
    }
    global SRC
    saved, SRC = SRC, tmp_path
    try:
        assert cycles(import_graph(known)) == [["stance.a", "stance.b"]]
    finally:
        SRC = saved


@pytest.mark.parametrize("name", sorted(_modules()))
def test_module_size(name):
    path = _modules()[name]
    lines = len(path.read_text().splitlines())
    assert lines <= MAX_LINES, f"{path.relative_to(SRC)}: {lines} lines (at most {MAX_LINES})"


@pytest.mark.parametrize(
    "path",
    sorted([*(PACKAGE / "fast" / "cpp").glob("*.h*"), *(PACKAGE / "fast").glob("*.cpp")]),
    ids=lambda p: p.name,
)
def test_compiled_source_size(path):
    """The compiled library's sources are modules too (one concept a file)."""
    lines = len(path.read_text().splitlines())
    assert lines <= MAX_LINES, f"{path.relative_to(SRC)}: {lines} lines (at most {MAX_LINES})"
