"""The kit's structure: dependencies run one way (layer by layer) and no module imports one that imports it
back; no module reaches into another's private names."""

from __future__ import annotations

import ast

from zptlib import REPO_ROOT

PACKAGES = ("zptlib", "data_gen")
#: zptlib's layers, lowest first: a module imports modules of its own layer or of lower ones only.
LAYERS = (("core",), ("io", "viz"), ("models",), ("fitting",), ("pipeline",), ("evaluation",), ("train",))


def _module_name(path) -> str:
    rel = path.relative_to(REPO_ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _files(pkg: str):
    return sorted(p for p in (REPO_ROOT / pkg).rglob("*.py") if "__pycache__" not in p.parts)


def _imports() -> dict[str, set[str]]:
    """Module -> kit modules it imports anywhere in its body (functions included)."""
    graph: dict[str, set[str]] = {}
    for pkg in PACKAGES:
        for path in _files(pkg):
            name = _module_name(path)
            deps = set()
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    deps |= {a.name for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    deps.add(node.module)
                    deps |= {f"{node.module}.{a.name}" for a in node.names}
            graph[name] = {d for d in deps if d.split(".")[0] in PACKAGES}
    modules = set(graph)
    # `from zptlib import lbs` names the module zptlib.core.lbs; `from zptlib.core.lbs import blend` the module.
    return {m: {d for d in deps if d in modules and d != m} for m, deps in graph.items()}


def test_zptlib_never_imports_data_gen():
    bad = {m: sorted(d for d in deps if d.startswith("data_gen")) for m, deps in _imports().items()}
    bad = {m: d for m, d in bad.items() if m.startswith("zptlib") and d}
    assert not bad, f"zptlib modules importing data_gen: {bad}"
    text = {str(p): p.read_text() for p in _files("zptlib")}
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


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "zptlib" or len(parts) < 2:
        return None  # the package itself (its version, REPO_ROOT) and __main__ sit above every layer
    for k, names in enumerate(LAYERS):
        if parts[1] in names:
            return k
    return None


def test_every_zptlib_module_is_in_a_layer():
    loose = [p for p in _files("zptlib") if len(p.relative_to(REPO_ROOT / "zptlib").parts) == 1]
    assert sorted(p.name for p in loose) == ["__init__.py", "__main__.py"], loose
    assert {p.relative_to(REPO_ROOT / "zptlib").parts[0] for p in _files("zptlib")} - {
        "__init__.py",
        "__main__.py",
    } == {n for names in LAYERS for n in names}


def test_layers_import_downwards_only():
    bad = []
    for m, deps in _imports().items():
        lm = _layer(m)
        if lm is None:
            continue
        for d in deps:
            ld = _layer(d)
            if ld is not None and ld > lm:
                bad.append(f"{m} ({LAYERS[lm]}) imports {d} ({LAYERS[ld]})")
    assert not bad, "imports against the layer order:\n" + "\n".join(sorted(bad))


def test_no_module_imports_another_modules_private_names():
    """``from zptlib.x import _y`` or ``x._y`` across kit modules (tests may reach in; the library may not)."""
    bad = []
    for pkg in PACKAGES:
        for path in _files(pkg):
            tree = ast.parse(path.read_text())
            mods = {}  # local alias -> kit module
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in PACKAGES:
                    for a in node.names:
                        if a.name.startswith("_") and not a.name.startswith("__"):
                            bad.append(f"{_module_name(path)}: from {node.module} import {a.name}")
                        mods[a.asname or a.name] = f"{node.module}.{a.name}"
                elif isinstance(node, ast.Import):
                    for a in node.names:
                        if a.name.split(".")[0] in PACKAGES:
                            mods[a.asname or a.name] = a.name
            for node in ast.walk(tree):
                if (
                    isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in mods
                    and node.attr.startswith("_") and not node.attr.startswith("__")
                ):  # fmt: skip
                    bad.append(f"{_module_name(path)}: {node.value.id}.{node.attr}")
    assert not bad, f"{len(bad)} private names used across modules:\n" + "\n".join(sorted(set(bad)))
