"""The layering of ``docs/layers.md`` (DESIGN.md's, every package placed), checked on the source.

Every import counts, at module level and inside functions (a lazy import is still a dependency); only the
exceptions listed in ``LAZY_UPWARD`` and ``CYCLES_PENDING`` below, each with its reason, are allowed.  A package
imports another package's public names, never its private modules or names; the simulator does not import SymPy;
the modules of one package do not import each other in a circle."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "idapbc"
LAYERS_DOC = ROOT / "docs" / "layers.md"

# (importing file, imported package): upward imports allowed because they are lazy and why
LAZY_UPWARD = {
    ("sim/_trajectory.py", "viz"): "Trajectory.plot draws itself with viz on request (DESIGN.md: the one upward import)",
}
# circles inside a package not yet broken, and why (each a set of module paths)
CYCLES_PENDING: dict[frozenset[str], str] = {}


def tiers(text: str) -> dict[str, int]:
    """``{package: tier}`` from the ```` ```layers ```` block of ``docs/layers.md`` (first line = top)."""
    block = re.search(r"```layers\n(.*?)```", text, re.S)
    assert block, f"{LAYERS_DOC} has no ```layers block"
    lines = [ln.strip() for ln in block.group(1).splitlines() if ln.strip()]
    out: dict[str, int] = {}
    for rank, line in enumerate(lines):
        for name in (n.strip() for n in line.split(",")):
            assert name not in out, f"{name} is on two tiers of {LAYERS_DOC}"
            out[name] = len(lines) - rank
    return out


TIERS = tiers(LAYERS_DOC.read_text())
FILES = sorted(p for p in SRC.rglob("*.py") if "data" not in p.relative_to(SRC).parts)
MODULES = {".".join(p.relative_to(SRC.parent).with_suffix("").parts).removesuffix(".__init__"): p for p in FILES}


def _package(path: Path) -> str:
    return path.relative_to(SRC).parts[0].removesuffix(".py")


def _rel(path: Path) -> str:
    return path.relative_to(SRC).as_posix()


def _dunder(name: str) -> bool:
    return name.startswith("__") and name.endswith("__")


def imports(path: Path, source: str | None = None):
    """``(module, names, lineno, lazy)`` for every import of ``path`` (or of ``source`` as if it were that file;
    relative imports resolved; ``from idapbc import errata`` gives the module ``idapbc.errata``); imports under
    ``if TYPE_CHECKING:`` are skipped (annotations)."""
    tree = ast.parse(path.read_text() if source is None else source)
    own = ".".join(path.relative_to(SRC.parent).with_suffix("").parts)
    package = own.removesuffix(".__init__") if path.name == "__init__.py" else own.rsplit(".", 1)[0]

    def visit(node: ast.AST, lazy: bool):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.orelse:
                yield from visit(sub, lazy)
            return
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, [], node.lineno, lazy
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            subs = [a.name for a in node.names if f"{base}.{a.name}" in MODULES]
            for name in subs:  # ``from idapbc.x import _y`` where _y is a module: the module is imported
                yield f"{base}.{name}", [], node.lineno, lazy
            rest = [a.name for a in node.names if a.name not in subs]
            if rest or not subs:
                yield base, rest, node.lineno, lazy
        inner = lazy or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        for child in ast.iter_child_nodes(node):
            yield from visit(child, inner)

    yield from visit(tree, False)


def test_layers_doc_places_every_package():
    missing = sorted({_package(p) for p in FILES} - set(TIERS))
    stale = sorted(set(TIERS) - {_package(p) for p in FILES})
    assert not missing, f"packages {missing} are not placed in the layering ({LAYERS_DOC})"
    assert not stale, f"{LAYERS_DOC} places packages that do not exist: {stale}"


def test_layers_doc_follows_design_order():
    """The packages DESIGN.md names keep its order: cli > reproduce, interop > scenarios > viz > sim > control > bounds
    > numeric > design > pde > model > expr > errors, _io."""
    order = ["cli", "reproduce", "scenarios", "viz", "sim", "control", "bounds", "numeric", "design", "pde", "model",
             "expr", "errors"]
    assert [TIERS[a] > TIERS[b] for a, b in zip(order, order[1:], strict=False)] == [True] * (len(order) - 1)
    assert TIERS["interop"] == TIERS["reproduce"] and TIERS["_io"] == TIERS["errors"]


@pytest.mark.parametrize("path", FILES, ids=_rel)
def test_imports_go_down_and_stay_public(path):
    pkg = _package(path)
    problems = []
    for module, names, line, lazy in imports(path):
        parts = module.split(".")
        where = f"{_rel(path)}:{line}"
        if parts[0] == "sympy" and pkg == "sim":
            problems.append(f"{where}: sim imports SymPy (code generation lives in numeric/)")
        if parts[0] != "idapbc":
            continue
        target = parts[1] if len(parts) > 1 else "__init__"
        if target == pkg or (target == "__init__" and names and all(_dunder(n) for n in names)):
            continue  # own package; or metadata of the root package (__version__), which every import loads first
        if TIERS[target] >= TIERS[pkg] and not (lazy and (_rel(path), target) in LAZY_UPWARD):
            problems.append(f"{where}: {pkg} imports {module} (same or higher layer"
                            f"{', lazily' if lazy else ''})")
        if any(p.startswith("_") for p in parts[2:]):
            problems.append(f"{where}: {pkg} imports the private module {module}")
        private = [n for n in names if n.startswith("_") and not _dunder(n)]
        if private:
            problems.append(f"{where}: {pkg} imports the private name(s) {private} of {module}")
    assert not problems, "\n".join(problems)


def test_declared_lazy_exceptions_exist_and_are_lazy():
    """Each listed exception is still needed, and only inside a function."""
    for (rel, target), why in LAZY_UPWARD.items():
        found = [lazy for module, _, _, lazy in imports(SRC / rel) if module.split(".")[1:2] == [target]]
        assert found, f"{rel} no longer imports {target}: drop the exception ({why})"
        assert all(found), f"{rel} imports {target} at module level; the exception allows it lazily only"


def _graph(package: str) -> dict[str, set[str]]:
    files = [p for p in FILES if _package(p) == package and len(p.relative_to(SRC).parts) > 1]
    own = {".".join(p.relative_to(SRC.parent).with_suffix("").parts).removesuffix(".__init__"): _rel(p) for p in files}
    graph: dict[str, set[str]] = {}
    for p in files:
        edges = set()
        for module, _, _, _ in imports(p):
            if module in own and own[module] != _rel(p):
                edges.add(own[module])
        graph[_rel(p)] = edges
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(frozenset(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


@pytest.mark.parametrize("package", sorted({_package(p) for p in FILES if p.parent != SRC}))
def test_no_import_cycles_inside_a_package(package):
    cycles = [c for c in _cycles(_graph(package)) if c not in CYCLES_PENDING]
    assert not cycles, f"modules of {package} import each other in a circle: {[sorted(c) for c in cycles]}"


def test_pending_cycles_still_exist():
    for cycle, why in CYCLES_PENDING.items():
        package = next(iter(cycle)).split("/")[0]
        assert cycle in _cycles(_graph(package)), f"{sorted(cycle)} is no longer a circle: drop it ({why})"


def test_checker_sees_imports_inside_functions():
    """The walk finds an import in a nested function and a relative one, and skips TYPE_CHECKING blocks."""
    text = ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from idapbc.sim import Trajectory\n"
            "def f():\n    def g():\n        from idapbc.scenarios import Scenario\n    from ._laws import LAWS\n")
    found = {(m, lazy) for m, _, _, lazy in imports(SRC / "control" / "_not_a_file.py", text)}
    assert ("idapbc.scenarios", True) in found and ("idapbc.control._laws", True) in found
    assert not any(m == "idapbc.sim" for m, _ in found)
