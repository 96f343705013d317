"""The shipped parameter files (config/<node>.yaml) state exactly the nodes' defaults, under a key
that applies to the node in any namespace."""

import pytest
import rclpy
import yaml
from rclpy.node import Node

from stewart_ros.ros import inverse_dynamics_node, rerun_viz_node, simulator_node, trajectory_publisher_node
from stewart_ros.ros.parameter_files import parameter_file

NODES = [("simulator", simulator_node), ("inverse_dynamics", inverse_dynamics_node),
         ("trajectory_publisher", trajectory_publisher_node), ("rerun_viz", rerun_viz_node)]  # fmt: skip


@pytest.mark.parametrize("name, module", NODES)
def test_config_file_matches_the_parameter_table(repo_root, name, module):
    text = (repo_root / "config" / f"{name}.yaml").read_text()
    document = yaml.safe_load(text)  # read back by a YAML parser: the generator writes valid YAML
    assert list(document) == [f"/**/{name}"]
    parameters = document[f"/**/{name}"]["ros__parameters"]
    assert parameters == {p.name: p.default for p in module.PARAMETERS}
    assert text == parameter_file(name), f"config/{name}.yaml is stale: python -m stewart_ros.ros.parameter_files"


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


def test_msg_docs_names_every_parameter(repo_root):
    text = (repo_root / "msg_docs" / "README.md").read_text()
    for module in (simulator_node, inverse_dynamics_node, trajectory_publisher_node, rerun_viz_node):
        for p in module.PARAMETERS:
            assert f"`{p.name}`" in text, f"{p.name} of {module.__name__} is not in msg_docs/README.md"
