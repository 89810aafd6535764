"""The import graph of labqc and drivers: no cycles, function-local imports only where lazy.

Every module under ``labqc/`` and ``drivers/`` is parsed with :mod:`ast` (nothing is
imported). An ``import a.b.c`` or ``from a.b import c`` inside the two packages is an edge
to the module it names and to each package ``__init__`` it runs on the way (those that are
not packages of the importer itself); imports under ``if TYPE_CHECKING:`` never run and do
not count. Module-level and function-level imports both count: a function-local import
only hides a cycle until the function runs.

Function-local imports of labqc/drivers modules are allowed only where a heavy import is
deliberately deferred (:data:`LAZY`); those edges are left out of the cycle check, since
deferring them is their point.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("labqc", "drivers")

#: Deliberate lazy imports: (importer prefix, imported prefix) -> why it is deferred. A prefix
#: covers the module and its submodules; "*" any module.
LAZY = {
    ("*", "labqc.report"): "matplotlib user: a QC run draws the PDF only when asked",
    ("*", "labqc.library.plots"): "matplotlib user (labqc library plot)",
    ("*", "labqc.design.plots"): "matplotlib user (labqc design --plot)",
    ("*", "labqc.qc.demo"): "acquisition and simulated-rig stack, for labqc demo only",
    ("*", "labqc.solvers.layer"): "FE stack (mesh, assembly, LCP kernels): finite specimens only",
    ("*", "labqc.fe"): "FE stack: finite specimens only",
    ("*", "drivers.sim"): "the simulated rig, for sim:// ports only",
    ("labqc.cli", "*"): "each command imports its stage when it runs: labqc --help stays fast",
    ("*", "labqc.signal._kernels"): "numba kernels: loaded (or compiled) on first use only",
    ("labqc.io.csvfile", "labqc.io.h5"): "h5py: a CSV trace never needs it",
}

#: Violations known when this test was written, in modules others were changing at the
#: time (to be fixed, then removed from here): the test fails on any *new* one.
KNOWN_CYCLES: set[tuple[str, str]] = set()
KNOWN_LOCAL: set[tuple[str, str]] = set()


# ---------------------------------------------------------------------------- the graph
def _modules(root: Path) -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = path
    return mods


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _ancestors(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:k]) for k in range(1, len(parts))]


def _imports(mod: str, path: Path, mods: dict[str, Path]):
    """(target module, line, function-local?, named?) of every labqc/drivers import of
    ``mod``; ``named`` is False for a package ``__init__`` that only runs on the way."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]

    def resolve(name: str | None) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    out = []

    def add(target: str | None, line: int, local: bool) -> None:
        if target is None or target == mod:
            return
        own = set(_ancestors(mod)) | {mod}
        for t in [target, *_ancestors(target)]:  # and the package __init__ files it runs
            if t in mods and t not in own:
                out.append((t, line, local, t == target))

    def visit(node: ast.AST, local: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for sub in child.orelse:
                    visit(sub, local)
                continue
            inner = local or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                ast.Lambda))
            if isinstance(child, ast.Import):
                for alias in child.names:
                    add(resolve(alias.name), child.lineno, inner)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base_parts = package.split(".")[:len(package.split(".")) - child.level + 1]
                    base = ".".join(base_parts + ([child.module] if child.module else []))
                else:
                    base = child.module or ""
                for alias in child.names:
                    # "from pkg import submodule" names the submodule, else the module itself
                    full = f"{base}.{alias.name}"
                    add(full if full in mods else resolve(base), child.lineno, inner)
            visit(child, inner)

    visit(tree, False)
    return out


def _lazy_reason(importer: str, target: str) -> str | None:
    def covers(prefix: str, name: str) -> bool:
        return prefix == "*" or name == prefix or name.startswith(prefix + ".")

    for (imp, tgt), why in LAZY.items():
        if covers(imp, importer) and covers(tgt, target):
            return why
    return None


def _graph(root: Path = ROOT):
    mods = _modules(root)
    edges: dict[str, dict[str, int]] = {m: {} for m in mods}
    local: dict[tuple[str, str], int] = {}
    for mod, path in mods.items():
        lazy_lines = set()
        for target, line, is_local, named in _imports(mod, path, mods):
            if is_local:
                if named and _lazy_reason(mod, target) is not None:
                    lazy_lines.add(line)  # deliberately deferred, with its packages
                if line in lazy_lines:
                    continue
                if named:
                    local.setdefault((mod, target), line)
            edges[mod].setdefault(target, line)
    return mods, edges, local


def _cycles(edges: dict[str, dict[str, int]]) -> list[list[str]]:
    """One shortest cycle through every strongly connected component (Tarjan + BFS)."""
    index, low, stack, on, comps = {}, {}, [], set(), []
    counter = [0]

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                strong(w)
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
                comps.append(set(comp))

    for v in sorted(edges):
        if v not in index:
            strong(v)
    cycles = []
    for comp in comps:
        start = min(comp)
        prev, frontier = {start: None}, [start]
        found = None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w in sorted(edges[v]):
                    if w == start:
                        found = v
                        break
                    if w in comp and w not in prev:
                        prev[w] = v
                        nxt.append(w)
                if found is not None:
                    break
            frontier = nxt
        path, v = [], found
        while v is not None:
            path.append(v)
            v = prev[v]
        cycles.append(path[::-1] + [start])
    return cycles


def _describe(cycle: list[str], edges) -> str:
    return " -> ".join(f"{a} (line {edges[a][b]})" for a, b in zip(cycle, cycle[1:],
                                                                   strict=False)) \
        + f" -> {cycle[-1]}"


def _key(cycle: list[str]) -> tuple[str, ...]:
    return tuple(sorted(set(cycle)))


# -------------------------------------------------------------------------------- tests
def test_graph_oracle_on_a_made_up_tree(tmp_path):
    """The parser and the cycle finder on a tiny tree whose graph is known by hand."""
    pkg = tmp_path / "labqc"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from labqc.sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("from labqc.sub.b import f\n")
    (pkg / "sub" / "b.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import labqc.a\n"
        "def f():\n    from labqc import c\n")
    (pkg / "c.py").write_text("from . import a\n")
    (tmp_path / "drivers").mkdir()
    mods, edges, local = _graph(tmp_path)
    assert set(mods) == {"labqc", "labqc.a", "labqc.c", "labqc.sub", "labqc.sub.b"}
    assert edges["labqc.a"] == {"labqc.sub": 1, "labqc.sub.b": 1}
    assert edges["labqc.sub.b"] == {"labqc.c": 5}, "TYPE_CHECKING import counted"
    assert edges["labqc.c"] == {"labqc.a": 1}
    assert local == {("labqc.sub.b", "labqc.c"): 5}
    (cycle,) = _cycles(edges)
    assert cycle[0] == cycle[-1] and set(cycle) == {"labqc.a", "labqc.sub.b", "labqc.c"}


def test_no_new_import_cycles():
    _, edges, _ = _graph()
    new = [c for c in _cycles(edges) if _key(c) not in KNOWN_CYCLES]
    assert not new, "import cycles:\n" + "\n".join(_describe(c, edges) for c in new)


def test_no_new_function_local_imports():
    _, _, local = _graph()
    new = sorted(k for k in local if k not in KNOWN_LOCAL)
    assert not new, ("function-local imports of labqc/drivers modules that are not a "
                     "deliberate lazy heavy import (move them to the top, or add them to "
                     "LAZY with the reason):\n" + "\n".join(
                         f"{a} line {local[(a, b)]}: {b}" for a, b in new))


def test_known_lists_hold_only_what_is_still_there():
    _, edges, local = _graph()
    still = {_key(c) for c in _cycles(edges)}
    gone = sorted(KNOWN_CYCLES - still) + sorted(KNOWN_LOCAL - set(local))
    assert not gone, f"fixed: remove from KNOWN_CYCLES / KNOWN_LOCAL: {gone}"


def test_import_graph_is_clean():
    _, edges, local = _graph()
    cycles = _cycles(edges)
    assert not cycles and not local, (
        "import cycles:\n" + "\n".join(_describe(c, edges) for c in cycles)
        + f"\nfunction-local imports: {sorted(local)}")
