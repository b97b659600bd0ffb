"""The package's structure is its architecture (docs/architecture.md): no import cycles, the pure layers
import no IO, every file fits on a few screens, and no class is a stack of mixins."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PURE = ("ndoarm.control", "ndoarm.trajectory", "ndoarm.motor", "ndoarm.identify")
IO = (
    "ndoarm.daemon",
    "ndoarm.bus",
    "ndoarm.ipc",
    "ndoarm.telemetry",
    "ndoarm.sim",
    "ndoarm.cli",
    "ndoarm.ros2",
)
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
    ("ndoarm.bus", "ndoarm.bus_fast", "ndoarm.ipc", "ndoarm.telemetry", "ndoarm.client", "ndoarm.ros2"),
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


# --- the tests' own rules (CONTRIBUTING: tests wait for events, never for time; randomness seeded) -------

TESTS = Path(__file__).resolve().parent
SHARED = ("support", "conftest")  # the modules a test module may import helpers from
# where a test may call time.sleep: the one polling helper, and a test whose behaviour is a late caller
SLEEP_OK = {
    ("support.py", "until"),
    ("test_daemon.py", "test_timer_skips_missed_periods_and_counts_them"),
    # the behaviour is an absence over time: no command on the bus once the motors' timeout has passed
    ("hil/test_hil.py", "test_kill_9_the_daemon_and_the_motors_time_out"),
}
SEEDED = ("random.Random", "np.random.default_rng", "numpy.random.default_rng", "default_rng")


def _dotted(node: ast.AST) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_dotted(node.value)}.{node.attr}"
    return ""


def _rule_breaks(name: str, source: str) -> list[str]:
    """What a test module ``name`` does against the rules: an import from another test module, a
    time.sleep outside SLEEP_OK, a seed from hash() (randomized per process for str), a generator
    without a seed or the global one."""
    out = []
    tree = ast.parse(source)
    where: dict[ast.AST, str] = {}
    for f in ast.walk(tree):
        if isinstance(f, ast.FunctionDef | ast.AsyncFunctionDef):
            for n in ast.walk(f):
                where.setdefault(n, f.name)
    for n in sorted((n for n in ast.walk(tree) if hasattr(n, "lineno")), key=lambda n: n.lineno):
        if isinstance(n, ast.ImportFrom):
            mods = [n.module] if n.module else [a.name for a in n.names]  # from . import test_x
            for m in mods:
                top = m.removeprefix("tests.").split(".")[0]
                if (n.level or m.startswith("tests.")) and top.startswith("test_"):
                    out.append(f"{name}:{n.lineno} imports from {top}: move it to support.py")
        if not isinstance(n, ast.Call):
            continue
        f = _dotted(n.func)
        if f in ("time.sleep", "sleep") and (name, where.get(n, "")) not in SLEEP_OK:
            out.append(f"{name}:{n.lineno} sleeps in {where.get(n, 'the module')}: wait for the event")
        elif f == "hash":
            out.append(f"{name}:{n.lineno} hash(): randomized per process, use zlib.crc32")
        elif f in SEEDED and not (n.args or n.keywords):
            out.append(f"{name}:{n.lineno} {f}() without a seed")
        elif f.startswith(("random.", "np.random.", "numpy.random.")) and f not in SEEDED:
            out.append(f"{name}:{n.lineno} {f}(): the global generator, unseeded")
    return out


BAD = """
import random, time
import numpy as np
from .test_ipc import Ndod
from . import test_daemon
def test_x():
    time.sleep(0.1)
    rnd = random.Random(hash(("a", 1)))
    np.random.default_rng()
    random.random()
"""


def test_the_rule_check_finds_each_break():
    got = [b.split(" ", 1)[1] for b in _rule_breaks("bad.py", BAD)]
    assert got == [
        "imports from test_ipc: move it to support.py",
        "imports from test_daemon: move it to support.py",
        "sleeps in test_x: wait for the event",
        "hash(): randomized per process, use zlib.crc32",
        "np.random.default_rng() without a seed",
        "random.random(): the global generator, unseeded",
    ], got


def test_no_test_imports_another_sleeps_for_an_event_or_draws_unseeded():
    breaks = [
        b for p in sorted(TESTS.rglob("*.py")) for b in _rule_breaks(str(p.relative_to(TESTS)), p.read_text())
    ]
    assert breaks == []
