"""The package's structure is its architecture (docs/architecture.md): no import cycles, the pure layers
import no IO, every file fits on a few screens, and no class is a stack of mixins."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PURE = ("ndoarm.control", "ndoarm.trajectory", "ndoarm.motor", "ndoarm.identify")
IO = ("ndoarm.daemon", "ndoarm.bus", "ndoarm.ipc", "ndoarm.telemetry", "ndoarm.sim", "ndoarm.cli")
MAX_FILE_LINES = 350
MAX_BASES = 2  # a class with more bases is a long class cut into mixins: model the concept instead


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted((SRC / "ndoarm").rglob("*.py")):
        parts = list(p.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _imports(path: Path, mods: dict[str, Path]) -> set[str]:
    """Every ndoarm module this one imports, at the top or inside a function."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        out |= {n for n in names if n in mods}
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    g = {m: _imports(p, mods) for m, p in mods.items()}
    return g


def _cycles(g: dict[str, set[str]]) -> list[list[str]]:
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g[v]:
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
            if len(comp) > 1 or v in g[v]:
                out.append(sorted(comp))

    for v in g:
        if v not in index:
            visit(v)
    return out


def _reach(g: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for w in g[todo.pop()]:
            if w not in seen:
                seen.add(w)
                todo.append(w)
    return seen


def test_no_import_cycles():
    assert _cycles(_graph()) == []


def test_the_pure_layers_import_no_io():
    g = _graph()
    bad = {m: sorted(x for x in _reach(g, m) if x.startswith(IO)) for m in g if m.startswith(PURE)}
    assert {m: v for m, v in bad.items() if v} == {}


def test_files_fit_on_a_few_screens():
    long_files = {
        m: n for m, p in _modules().items() if (n := len(p.read_text().splitlines())) > MAX_FILE_LINES
    }
    assert long_files == {}


def test_no_class_has_more_than_two_bases():
    many = {}
    for m, p in _modules().items():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ClassDef) and len(node.bases) > MAX_BASES:
                many[f"{m}.{node.name}"] = len(node.bases)
    assert many == {}


LAYERS = (  # docs/architecture.md, top to bottom: a module may import its own layer and the ones above
    ("ndoarm", "ndoarm.config", "ndoarm.logs"),
    ("ndoarm.control", "ndoarm.trajectory", "ndoarm.motor", "ndoarm.identify"),
    ("ndoarm.bus", "ndoarm.bus_fast", "ndoarm.ipc", "ndoarm.telemetry", "ndoarm.client"),
    ("ndoarm.sim",),
    ("ndoarm.offline",),
    ("ndoarm.daemon",),
    ("ndoarm.schema",),  # the whole config file's schema: every section's owner above it
    ("ndoarm.cli", "ndoarm.demo"),
)


def _layer(m: str) -> int:
    best = (-1, 0)
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (m == p or m.startswith(p + ".")) and len(p) > best[1]:
                best = (i, len(p))
    assert best[0] >= 0, m
    return best[0]


def test_each_layer_imports_only_the_layers_above_it():
    g = _graph()
    bad = sorted(f"{m} -> {x}" for m in g for x in g[m] if _layer(x) > _layer(m))
    assert bad == []
