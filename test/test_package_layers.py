"""The package's layers (CONTRIBUTING.md): no module imports from a layer above its own, at the top of
the module or inside a function, and the imports at the tops of the modules make no cycle. Read from
the sources (ast), not from what happens to be imported."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "stewart_ros"

# model -> sim -> adapters -> apps; the package top's shared modules each where their imports put them.
LAYERS = {
    "stewart_ros.model": 1,
    "stewart_ros.sim": 2,
    "stewart_ros.viz": 3,
    "stewart_ros.bags": 3,
    "stewart_ros.ros": 3,
    "stewart_ros.sweep": 3,
    "stewart_ros.envs": 3,
    "stewart_ros.description": 3,
    "stewart_ros.apps": 4,
    "stewart_ros": 3,  # __init__.py: the Python API over the simulation
    "stewart_ros.contract": 0,  # the topic contract as data: imports nothing of the package
    "stewart_ros.resources": 0,
    "stewart_ros.processes": 0,
    "stewart_ros.plot_style": 0,
    "stewart_ros.csv_io": 2,  # trajectories and states as CSV: over the model
    "stewart_ros.node_parameters": 3,  # the nodes' interfaces, over the simulation's configurations
    "stewart_ros.contract_docs": 4,  # a command: writes config/ and msg_docs from the interfaces
}


def module_of(path: Path) -> str:
    parts = path.with_suffix("").relative_to(PACKAGE.parent).parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_of(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def layer(module: str) -> int:
    name = module
    while name not in LAYERS:
        name = name.rsplit(".", 1)[0]
    return LAYERS[name]


def imports(path: Path, top_only: bool) -> set[str]:
    """The package's modules that a file imports (a package named for one of its modules is not counted)."""
    tree = ast.parse(path.read_text(), str(path))
    nodes = tree.body if top_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                found.add(full if full in MODULES else node.module)
    found = {name for name in found if name in MODULES}
    if found - {"stewart_ros"}:
        found.discard("stewart_ros")  # `from stewart_ros import contract` is an import of stewart_ros.contract
    return found


def test_every_module_has_a_layer_and_none_imports_from_above_its_own():
    upward = [
        f"{module} (layer {layer(module)}) imports {imported} (layer {layer(imported)})"
        for module, path in MODULES.items()
        for imported in sorted(imports(path, top_only=False))
        if layer(imported) > layer(module)
    ]
    assert not upward, "\n".join(upward)


def test_the_imports_at_the_tops_of_the_modules_make_no_cycle():
    graph = {module: imports(path, top_only=True) - {module} for module, path in MODULES.items()}
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    cycles = []

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for imported in sorted(graph[module]):
            if state.get(imported) == 1:
                cycles.append(" -> ".join(path[path.index(imported) :] + [imported]))
            elif imported not in state:
                visit(imported, path + [imported])
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert not cycles, "\n".join(cycles)


def test_the_check_sees_an_upward_import(tmp_path):
    """A model module that imported the simulation would be named (the reading is not vacuous)."""
    path = tmp_path / "model_module.py"
    path.write_text("def f():\n    from stewart_ros.sim.simulation import Simulation\n")
    assert imports(path, top_only=False) == {"stewart_ros.sim.simulation"}
    assert imports(path, top_only=True) == set()
    assert layer("stewart_ros.sim.simulation") > layer("stewart_ros.model.dynamics")
