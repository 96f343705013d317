"""The shipped parameter files (config/<node>.yaml) state exactly the nodes' defaults."""

import pytest
import yaml

from stewart_ros.ros import inverse_dynamics_node, rerun_viz_node, simulator_node, trajectory_publisher_node
from stewart_ros.ros.parameter_files import parameter_file


@pytest.mark.parametrize(
    "name, module",
    [("simulator", simulator_node), ("inverse_dynamics", inverse_dynamics_node),
     ("trajectory_publisher", trajectory_publisher_node), ("rerun_viz", rerun_viz_node)],  # fmt: skip
)
def test_config_file_matches_the_parameter_table(repo_root, name, module):
    text = (repo_root / "config" / f"{name}.yaml").read_text()
    document = yaml.safe_load(text)  # read back by a YAML parser: the generator writes valid YAML
    parameters = document[name]["ros__parameters"]
    assert parameters == {p.name: p.default for p in module.PARAMETERS}
    assert text == parameter_file(name), f"config/{name}.yaml is stale: python -m stewart_ros.ros.parameter_files"


def test_msg_docs_names_every_parameter(repo_root):
    text = (repo_root / "msg_docs" / "README.md").read_text()
    for module in (simulator_node, inverse_dynamics_node, trajectory_publisher_node, rerun_viz_node):
        for p in module.PARAMETERS:
            assert f"`{p.name}`" in text, f"{p.name} of {module.__name__} is not in msg_docs/README.md"
