"""The shipped parameter files (config/<node>.yaml) state exactly the nodes' defaults, under a key
that applies to the node in any namespace."""

import re

import pytest
import rclpy
import yaml
from rclpy.node import Node

from stewart_ros.contract_docs import COMMAND, parameter_file
from stewart_ros.ros import inverse_dynamics_node, rerun_viz_node, simulator_node, trajectory_publisher_node

NODES = [
    ("simulator", simulator_node),
    ("inverse_dynamics", inverse_dynamics_node),
    ("trajectory_publisher", trajectory_publisher_node),
    ("rerun_viz", rerun_viz_node),
]


@pytest.mark.parametrize("name, module", NODES)
def test_config_file_matches_the_parameter_table(repo_root, name, module):
    text = (repo_root / "config" / f"{name}.yaml").read_text()
    document = yaml.safe_load(text)  # read back by a YAML parser: the generator writes valid YAML
    assert list(document) == [f"/**/{name}"]
    parameters = document[f"/**/{name}"]["ros__parameters"]
    assert parameters == {p.name: p.default for p in module.PARAMETERS}
    assert text == parameter_file(name), f"config/{name}.yaml is stale: {COMMAND}"


@pytest.mark.parametrize("name, module", NODES)
@pytest.mark.parametrize("namespace", ["/", "/stewart", "/lab/cell_2"])
def test_config_file_applies_under_a_namespace(repo_root, tmp_path, name, module, namespace):
    """rcl's own matching of the file's key: a copy with one value changed reaches a node of that
    name in the namespace (no DDS traffic: the parameter is read at declaration)."""
    document = yaml.safe_load((repo_root / "config" / f"{name}.yaml").read_text())
    (key,) = document
    changed = next(p for p in module.PARAMETERS if isinstance(p.default, str))
    document[key]["ros__parameters"][changed.name] = "from the file"
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(document))
    context = rclpy.Context()
    rclpy.init(args=["test", "--ros-args", "-r", f"__ns:={namespace}", "--params-file", str(path)], context=context)
    try:
        node = Node(name, context=context)
        assert node.get_fully_qualified_name() == f"{namespace.rstrip('/')}/{name}"
        assert node.declare_parameter(changed.name, changed.default).value == "from the file"
        node.destroy_node()
    finally:
        context.try_shutdown()


def _msg_docs_parameter_rows(text: str) -> dict[str, list[tuple[list[str], str, str]]]:
    """Per node (its '## Node `name`' section): the rows of its parameter table as (names, type
    cell, default cell), read from the markdown alone."""
    tables: dict[str, list] = {}
    node, in_table = None, False
    for line in text.splitlines():
        heading = re.match(r"## Node `(\w+)`", line)
        if line.startswith("## "):
            node, in_table = (heading.group(1) if heading else None), False
            continue
        if node and line.startswith("| parameter | type | default |"):
            in_table = True
            continue
        if in_table and not line.startswith("|"):
            in_table = False
        if in_table and line.startswith("| `"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]
            tables.setdefault(node, []).append((re.findall(r"`(\w+)`", cells[0]), cells[1], cells[2]))
    return tables


def _documented_type(p) -> str:
    if isinstance(p.default, list):
        return f"double[{p.length}]" if p.length else "double[]"
    return {str: "string", bool: "bool", int: "int", float: "double"}[type(p.default)]


def _documented_default(p) -> str:
    """How the table writes a default: as YAML would (`true`, `0.0`, `""`, `[0, 0, 0, 1]`)."""
    value = p.default
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value if value else '""'
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    return repr(value)


def test_msg_docs_parameter_tables_state_each_type_and_default(repo_root):
    """Each node's table in msg_docs gives every parameter the node declares, once, with its type and
    default (a default may be explained after ` = `); a row 'as `node`' says the parameters are
    another node's, and then they are, type and default."""
    tables = _msg_docs_parameter_rows((repo_root / "msg_docs" / "README.md").read_text())
    declared = {name: {p.name: p for p in module.PARAMETERS} for name, module in NODES}
    assert set(tables) == set(declared)
    for node, rows in tables.items():
        documented = [name for names, _, _ in rows for name in names]
        assert sorted(documented) == sorted(declared[node]), (node, set(documented) ^ set(declared[node]))
        for names, type_cell, default_cell in rows:
            other = re.fullmatch(r"as `(\w+)`", default_cell)
            if other:
                for name in names:
                    theirs = declared[other.group(1)][name]
                    assert (declared[node][name].default, _documented_type(declared[node][name])) == (
                        theirs.default,
                        _documented_type(theirs),
                    ), (node, name)
                continue
            shown = re.findall(r"`([^`]*)`", default_cell.split(" = ")[0])
            assert len(shown) in (1, len(names)), (node, names, default_cell)
            for name, value in zip(names, shown * len(names) if len(shown) == 1 else shown):
                p = declared[node][name]
                assert type_cell == _documented_type(p), (node, name, type_cell, _documented_type(p))
                assert value == _documented_default(p), (node, name, value, _documented_default(p))
