"""The shipped parameter files, config/<node>.yaml, written from the nodes' parameter tables (the one
place defaults are defined): ``python -m stewart_ros.ros.parameter_files [CONFIG_DIR]``.
test_ros_config checks that the files in the repository are exactly what this writes."""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

NODES = {
    "simulator": "stewart_ros.ros.simulator_node",
    "inverse_dynamics": "stewart_ros.ros.inverse_dynamics_node",
    "trajectory_publisher": "stewart_ros.ros.trajectory_publisher_node",
    "rerun_viz": "stewart_ros.ros.rerun_viz_node",
}


def _yaml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    return repr(value)


def parameter_file(name: str) -> str:
    """The text of config/<name>.yaml: every parameter of the node at its default, described."""
    table = importlib.import_module(NODES[name]).PARAMETERS
    lines = [
        f"# Defaults of the {name} node (ros2 run stewart_ros {name} --ros-args --params-file config/{name}.yaml).",
        "# Meaning, units and choices: msg_docs/README.md, or --help. Written by python -m stewart_ros.ros.parameter_files.",
        f"/**/{name}:",
        "  ros__parameters:",
    ]
    for p in table:
        lines.append(f"    {p.name}: {_yaml_value(p.default)}  # {p.description}")
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    directory = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parents[2] / "config"
    for name in NODES:
        (directory / f"{name}.yaml").write_text(parameter_file(name))
        print(f"wrote {directory / f'{name}.yaml'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
