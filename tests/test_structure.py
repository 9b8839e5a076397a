"""The kit's structure: dependencies run one way and no module imports one that imports it back."""

from __future__ import annotations

import ast

from zptlib import REPO_ROOT

PACKAGES = ("zptlib", "data_gen")


def _imports() -> dict[str, set[str]]:
    """Module -> kit modules it imports anywhere in its body (functions included)."""
    graph: dict[str, set[str]] = {}
    for pkg in PACKAGES:
        for path in sorted((REPO_ROOT / pkg).glob("*.py")):
            name = f"{pkg}.{path.stem}" if path.stem != "__init__" else pkg
            deps = set()
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    deps |= {a.name for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    deps.add(node.module)
                    deps |= {f"{node.module}.{a.name}" for a in node.names}
            graph[name] = {d for d in deps if d.split(".")[0] in PACKAGES}
    modules = set(graph)
    # `from zptlib import lbs` names the module zptlib.lbs; `from zptlib.lbs import blend` the module.
    return {m: {d for d in deps if d in modules and d != m} for m, deps in graph.items()}


def test_zptlib_never_imports_data_gen():
    bad = {m: sorted(d for d in deps if d.startswith("data_gen")) for m, deps in _imports().items()}
    bad = {m: d for m, d in bad.items() if m.startswith("zptlib") and d}
    assert not bad, f"zptlib modules importing data_gen: {bad}"
    text = {p.name: p.read_text() for p in (REPO_ROOT / "zptlib").glob("*.py")}
    assert not [n for n, t in text.items() if "data_gen" in t]


def test_no_import_cycles():
    graph = _imports()
    graph = {m: {d for d in deps if d not in PACKAGES} for m, deps in graph.items()}
    state: dict[str, int] = {}
    cycles = []

    def visit(m, path):
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                cycles.append(path[path.index(d) :] + [d])
            elif d not in state:
                visit(d, path + [d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, f"import cycles: {cycles}"
