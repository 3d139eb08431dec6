"""The picture of the house (docs/architecture.md), kept true: every import goes down the package diagram, control/
needs no simulator, and no module imports itself back through another.

Every ``import`` counts, those inside functions too: an import that is deferred to a call still ties the packages.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "cosurgeon"

#: The packages from the bottom up (docs/architecture.md). A module may import its own package and those below it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "geometry", "provenance", "_version"),
    ("backend",),
    ("sim",),
    ("task",),
    ("envs",),
    ("experts",),
    ("data",),
    ("agents",),
    ("robots",),
    ("operators",),
    ("control",),
    ("trial",),
    ("study",),
    ("render", "bench"),
    ("reproduce",),
    ("web",),
    ("cli",),
)
RANK = {pkg: i for i, layer in enumerate(LAYERS) for pkg in layer}
#: control/ is the per-tick maths: below it, it reads only these modules (no simulator, no env, no robot).
CONTROL_MAY_IMPORT = ("cosurgeon.errors", "cosurgeon.geometry", "cosurgeon.task", "cosurgeon.operators.base")


def _modules() -> dict[str, Path]:
    out = {}
    for path in SRC.rglob("*.py"):
        parts = path.relative_to(SRC.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """The cosurgeon modules ``name`` imports (``from a import b`` counts ``a.b`` when that is a module)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("cosurgeon"))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("cosurgeon"):
                continue
            subs = {f"{mod}.{a.name}" for a in node.names} & MODULES.keys()
            found.update(subs or {mod})
    return {m for m in found if m != name}


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_every_package_is_in_the_diagram() -> None:
    packages = {_package(m) for m in MODULES} - {""}
    assert packages <= RANK.keys(), f"add {sorted(packages - RANK.keys())} to LAYERS and docs/architecture.md"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_go_down_the_diagram(name: str) -> None:
    own = _package(name)
    if not own:  # cosurgeon/__init__ registers the environment
        return
    upward = sorted(m for m in GRAPH[name] if _package(m) and RANK[_package(m)] > RANK[own])
    assert not upward, f"{name} ({own}) imports a package above it: {upward}"


def test_control_needs_no_simulator() -> None:
    bad = {
        name: sorted(m for m in deps if _package(m) != "control" and not m.startswith(CONTROL_MAY_IMPORT))
        for name, deps in GRAPH.items()
        if _package(name) == "control"
    }
    assert not {k: v for k, v in bad.items() if v}


def test_no_import_cycle() -> None:
    """No strongly connected component of more than one module (Tarjan's algorithm over every import)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in GRAPH.get(v, ()):
            if w not in GRAPH:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    assert not cycles


def test_the_checker_sees_an_upward_import() -> None:
    """The rule can fail: control importing the trial loop would be reported."""
    deps = GRAPH["cosurgeon.control.controller"] | {"cosurgeon.trial.loop"}
    assert [m for m in deps if RANK[_package(m)] > RANK["control"]] == ["cosurgeon.trial.loop"]


def test_package_sizes_are_reported() -> None:
    """Modules over 600 lines, listed (the structure issue allows at most 3)."""
    sizes = defaultdict(int)
    for name, path in MODULES.items():
        sizes[name] = len(path.read_text().splitlines())
    big = sorted(n for n, s in sizes.items() if s > 600)
    assert len(big) <= 3, big
