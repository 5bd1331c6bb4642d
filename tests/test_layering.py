"""The house keeps its shape: packages by stage of the flow, imports pointing one way, no cycle.

The import graph is read from the sources (every ``import`` statement, function-level ones included,
relative ones resolved), so a lazy import cannot hide an arrow. Importing ``a.b.c`` runs
``a/__init__`` and ``a/b/__init__`` first, so each module also depends on its parent packages: that
is how "a package's ``__init__`` counts" for cycles. See ``docs/architecture.md``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "starsplus"

#: Rank of each top-level part of the package: a module may import parts of equal or lower rank only.
RANKS = {
    "errors": 0,
    # the foundation: plain data and settings every stage uses
    "geo": 1, "types": 1, "config": 1, "datadir": 1, "diskcache": 1, "_compile": 1, "_pool": 1, "_sort": 1, "_version": 1,
    # the stages of one run, in the order data flows through them
    # rundir (the run directory's contract: write, read, schema, metrics) imports nothing of the
    # simulator; run (config -> simulation -> run directory) stands above both
    "inputs": 2, "oracle": 3, "rundir": 3, "model": 4, "dispatch": 5, "sim": 6, "run": 7, "analysis": 8,
    # the thin layers on top
    "api": 9, "cli": 10, "__main__": 11,
}
AUDIT = "audit"  #: independent checker: it imports nothing of starsplus but starsplus.errors
MAX_ROOT_MODULES = 12


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(SRC.rglob("*.py")):
        parts = ["starsplus", *p.relative_to(SRC).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The starsplus modules ``name`` imports (explicitly)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            if t in modules and t != name:
                found.add(t)
    return found


def _parents(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def _part(name: str) -> str:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else ""


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def test_every_part_has_a_rank(graph):
    unknown = sorted({_part(m) for m in graph} - set(RANKS) - {AUDIT, ""})
    assert not unknown, f"parts of the package with no place in the layering: {unknown} (add them to RANKS)"


def test_imports_point_down_the_flow(graph):
    bad = []
    for mod, deps in graph.items():
        src = _part(mod) or "types"  # the package root: foundation rank
        for dep in deps:
            dst = _part(dep)
            if dst in ("", src):
                continue  # the package root (it imports nothing) and the module's own package
            if src == AUDIT:
                if dep != "starsplus.errors":
                    bad.append(f"{mod} -> {dep} (the audit imports nothing of the simulator)")
            elif dst == AUDIT:
                if RANKS[src] < RANKS["analysis"]:
                    bad.append(f"{mod} -> {dep} (only analysis, api and cli run the audit)")
            elif RANKS[dst] > RANKS[src]:
                bad.append(f"{mod} -> {dep} ({src} is rank {RANKS[src]}, {dst} rank {RANKS[dst]})")
    assert not bad, "imports against the flow:\n" + "\n".join(sorted(bad))


def test_no_import_cycle(graph):
    # each module also depends on the __init__ of every package above it
    full = {m: deps | {p for p in _parents(m) if p in graph} for m, deps in graph.items()}
    colour: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        colour[m] = 1
        stack.append(m)
        for d in sorted(full[m]):
            if colour.get(d, 0) == 0:
                visit(d)
            elif colour[d] == 1:
                cycles.append(stack[stack.index(d):] + [d])
        stack.pop()
        colour[m] = 2

    for m in sorted(full):
        if colour.get(m, 0) == 0:
            visit(m)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_one_job_per_folder(graph):
    """sim/ is the loop; the rebalancers stand beside the dispatchers; SimState with its
    implementation; the compile-ahead machinery is one private package that knows no kernel."""
    sim = {m.rsplit(".", 1)[1] for m in graph if m.startswith("starsplus.sim.")}
    assert sim <= {"simulate", "checkpoint", "limits", "pipeline", "inputcheck"}, sim
    assert "starsplus.dispatch.rebalance" in graph
    from starsplus.dispatch import protocol, state

    assert protocol.SimState is state.SimState and state.Simulation.__module__ == state.SimState.__module__
    compile_ = {m for m in graph if m.startswith("starsplus._compile")}
    assert compile_ == {"starsplus._compile", "starsplus._compile.cache", "starsplus._compile.ahead"}
    for m in compile_:  # what to compile comes from the callers (the loop, a dispatcher's warmup)
        assert graph[m] <= compile_ | {"starsplus.diskcache"}, (m, graph[m])
    forks = {m for m, deps in graph.items() if "starsplus._compile.ahead" in deps} - compile_
    assert forks <= {"starsplus.sim.simulate"} | {m for m in graph if m.startswith("starsplus.dispatch.")}, forks


def test_package_inits_import_nothing():
    for init in sorted(SRC.rglob("__init__.py")):
        tree = ast.parse(init.read_text())
        imports = [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))
                   and not (isinstance(n, ast.ImportFrom) and n.module == "__future__")]
        assert not imports, f"{init.relative_to(SRC)} imports modules (a package's __init__ holds a docstring only)"


def test_root_is_small():
    root = sorted(p.name for p in SRC.glob("*.py"))
    assert len(root) <= MAX_ROOT_MODULES, f"{len(root)} modules at the package root: {root}"


def test_audit_columns_match_the_contract():
    """The audit keeps its own copy of the columns it reads; they must be part of the contract."""
    from starsplus.audit import read as audit_read
    from starsplus.rundir import schema

    for name in ("REQUEST_COLUMNS", "STOP_COLUMNS", "VEHICLE_COLUMNS", "EDGE_COLUMNS", "NODE_COLUMNS"):
        assert set(getattr(audit_read, name)) <= set(getattr(schema, name)), name
