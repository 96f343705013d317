"""The launch files of launch/, loaded with a stand-in for the ROS 2 launch API (``launch`` and
``launch_ros`` are not on PyPI): a module tree put in sys.modules whose classes take the real
constructors' parameters and only record them.

Each file must load, and everything it names must exist: the executables (setup.py's
CONSOLE_SCRIPTS, or robot_state_publisher and rviz2 from other packages), every parameter it sets
(the node's PARAMETERS table), every file (in the source tree and installed by setup.py to
share/stewart_ros), every launch argument it reads (declared in the file) and passes to an
included file (declared there). Parameter files must name the node they are given to.
"""

import ast
import importlib
import importlib.util
import os
import sys
import types
from pathlib import Path

import pytest
import yaml

from stewart_ros.description.urdf import robot_description
from stewart_ros.model.platform import paper_platform

REPO = Path(__file__).resolve().parent.parent
LAUNCH_FILES = sorted((REPO / "launch").glob("*.launch.py"))
EXTERNAL_EXECUTABLES = {("robot_state_publisher", "robot_state_publisher"), ("rviz2", "rviz2")}
EXECUTE_PROCESS_OPTIONS = {
    "output",
    "condition",
    "emulate_tty",
    "respawn",
    "respawn_delay",
    "additional_env",
    "sigterm_timeout",
    "sigkill_timeout",
    "prefix",
    "cwd",
    "env",
    "log_cmd",
    "on_exit",
}
STANDARD_PARAMETERS = {"use_sim_time"}  # every rclpy node declares it


# -- the stand-in ------------------------------------------------------------------------------


class Recorded:
    def __repr__(self):
        return f"{type(self).__name__}({vars(self)})"


class LaunchDescription(Recorded):
    def __init__(self, initial_entities=None, *, deprecated_reason=None):
        self.entities = list(initial_entities or [])


class Action(Recorded):
    def __init__(self, *, condition=None):
        self.condition = condition


class DeclareLaunchArgument(Action):
    def __init__(self, name, *, default_value=None, description=None, choices=None, **kwargs):
        super().__init__(**kwargs)
        self.name, self.default_value, self.description, self.choices = name, default_value, description, choices


class IncludeLaunchDescription(Action):
    def __init__(self, launch_description_source, *, launch_arguments=None, **kwargs):
        super().__init__(**kwargs)
        self.source, self.launch_arguments = launch_description_source, list(launch_arguments or [])


class OpaqueFunction(Action):
    def __init__(self, *, function, args=None, kwargs=None, **left_over_kwargs):
        super().__init__(**left_over_kwargs)
        self.function, self.args, self.kwargs = function, args or [], kwargs or {}


class GroupAction(Action):
    def __init__(self, actions, *, scoped=True, forwarding=True, launch_configurations=None, **kwargs):
        super().__init__(**kwargs)
        self.actions = list(actions)


class Node(Action):
    def __init__(
        self,
        *,
        executable,
        package=None,
        name=None,
        namespace=None,
        exec_name=None,
        parameters=None,
        remappings=None,
        ros_arguments=None,
        arguments=None,
        **kwargs,
    ):
        unknown = set(kwargs) - EXECUTE_PROCESS_OPTIONS
        assert not unknown, f"Node({executable}): no such option(s) {unknown}"
        super().__init__(condition=kwargs.get("condition"))
        self.executable, self.package, self.name, self.namespace = executable, package, name, namespace
        self.parameters, self.arguments = list(parameters or []), list(arguments or [])


class PythonLaunchDescriptionSource(Recorded):
    def __init__(self, launch_file_path):
        self.path = launch_file_path


class IfCondition(Recorded):
    def __init__(self, predicate_expression):
        self.predicate = predicate_expression


class UnlessCondition(IfCondition):
    pass


class LaunchConfiguration(Recorded):
    used: set = set()

    def __init__(self, variable_name, *, default=None):
        self.name = variable_name
        LaunchConfiguration.used.add(variable_name)


class PathJoinSubstitution(Recorded):
    def __init__(self, substitutions):
        self.parts = list(substitutions)


class FindPackageShare(Recorded):
    def __init__(self, package):
        self.package = package


class ParameterValue(Recorded):
    def __init__(self, value, *, value_type=None):
        self.value, self.value_type = value, value_type


STAND_IN = {
    "launch": {"LaunchDescription": LaunchDescription},
    "launch.actions": {
        c.__name__: c for c in (DeclareLaunchArgument, IncludeLaunchDescription, OpaqueFunction, GroupAction)
    },
    "launch.conditions": {"IfCondition": IfCondition, "UnlessCondition": UnlessCondition},
    "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration, "PathJoinSubstitution": PathJoinSubstitution},
    "launch.launch_description_sources": {"PythonLaunchDescriptionSource": PythonLaunchDescriptionSource},
    "launch_ros": {},
    "launch_ros.actions": {"Node": Node},
    "launch_ros.substitutions": {"FindPackageShare": FindPackageShare},
    "launch_ros.parameter_descriptions": {"ParameterValue": ParameterValue},
}


@pytest.fixture
def launch_api(monkeypatch):
    for name, members in STAND_IN.items():
        module = types.ModuleType(name)
        module.__path__ = []  # a package, so its submodules import
        for key, value in members.items():
            setattr(module, key, value)
        monkeypatch.setitem(sys.modules, name, module)
        parent, _, child = name.rpartition(".")
        if parent:
            setattr(sys.modules[parent], child, module)


class LoadedFile:
    """A launch file's description, its declared arguments (name -> default) and the arguments it
    reads."""

    def __init__(self, path: Path):
        LaunchConfiguration.used = set()
        spec = importlib.util.spec_from_file_location(path.name.replace(".", "_"), path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        self.path = path
        self.description = module.generate_launch_description()
        assert isinstance(self.description, LaunchDescription), path
        self.declared = {
            e.name: e.default_value for e in self.description.entities if isinstance(e, DeclareLaunchArgument)
        }
        self.entities = list(self._walk(self.description.entities))
        self.used = set(LaunchConfiguration.used)

    def perform_substitution(self, substitution):
        return resolve(substitution, self.declared)

    def _walk(self, entities):
        for entity in entities:
            if isinstance(entity, GroupAction):
                yield from self._walk(entity.actions)
            elif isinstance(entity, OpaqueFunction):
                # launch passes a LaunchContext; what these functions use of it is perform_substitution.
                yield from self._walk(entity.function(self, *entity.args, **entity.kwargs) or [])
            else:
                yield entity

    def nodes(self):
        return [e for e in self.entities if isinstance(e, Node)]


def resolve(value, arguments: dict) -> str:
    """A substitution as text, with the launch arguments at their defaults; stewart_ros's share
    directory is the source tree (installation is checked separately)."""
    if isinstance(value, str):
        return value
    if isinstance(value, LaunchConfiguration):
        return arguments[value.name]
    if isinstance(value, FindPackageShare):
        assert value.package == "stewart_ros", f"a file of another package: {value.package}"
        return str(REPO)
    if isinstance(value, PathJoinSubstitution):
        return os.path.join(*(resolve(part, arguments) for part in value.parts))
    if isinstance(value, (list, tuple)):
        return "".join(resolve(part, arguments) for part in value)
    raise AssertionError(f"cannot resolve {value!r}")


# -- what the package provides ----------------------------------------------------------------------


def console_scripts() -> dict[str, str]:
    """name -> module of setup.py's CONSOLE_SCRIPTS, read without running setup.py."""
    tree = ast.parse((REPO / "setup.py").read_text())
    (value,) = [
        node.value
        for node in tree.body
        if isinstance(node, ast.Assign)
        and any(isinstance(t, ast.Name) and t.id == "CONSOLE_SCRIPTS" for t in node.targets)
    ]
    entries = ast.literal_eval(value)
    return {name.strip(): target.split(":")[0].strip() for name, target in (e.split("=") for e in entries)}


def installed_files(monkeypatch) -> dict[Path, Path]:
    """Installed path relative to share/stewart_ros -> source file, from setup.py's data_files as
    setuptools reads them."""
    from distutils.core import run_setup

    monkeypatch.chdir(REPO)
    distribution = run_setup("setup.py", stop_after="init")
    share = Path("share") / "stewart_ros"
    files = {}
    for destination, sources in distribution.data_files:
        destination = Path(destination)
        if destination.is_relative_to(share):
            for source in sources:
                files[destination.relative_to(share) / Path(source).name] = REPO / source
    return files


def parameter_names(executable: str) -> set[str]:
    module = importlib.import_module(console_scripts()[executable])
    return {p.name for p in module.PARAMETERS}


def share_file(value, arguments, installed) -> Path:
    """The file a substitution names under stewart_ros's share directory: it exists and is installed."""
    path = Path(resolve(value, arguments))
    assert path.is_file(), f"{path} does not exist"
    relative = path.relative_to(REPO)
    assert relative in installed, f"{relative} is not installed by setup.py (data_files)"
    return path


# -- the tests -------------------------------------------------------------------------------------


def test_there_are_the_three_launch_files():
    assert [p.name for p in LAUNCH_FILES] == ["lockstep.launch.py", "realtime.launch.py", "viewer.launch.py"]


def test_every_launch_file_and_rviz_config_is_installed(monkeypatch):
    installed = installed_files(monkeypatch)
    for path in LAUNCH_FILES + sorted((REPO / "rviz").glob("*.rviz")):
        assert path.relative_to(REPO) in installed, path


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=lambda p: p.name)
def test_everything_a_launch_file_names_exists(launch_api, monkeypatch, path):
    installed = installed_files(monkeypatch)
    scripts = console_scripts()
    loaded = LoadedFile(path)
    assert loaded.used <= set(loaded.declared), f"undeclared launch arguments {loaded.used - set(loaded.declared)}"
    assert loaded.nodes(), "starts no node"
    for node in loaded.nodes():
        if node.package != "stewart_ros":
            assert (node.package, node.executable) in EXTERNAL_EXECUTABLES, (node.package, node.executable)
        else:
            assert node.executable in scripts, f"{node.executable} is not in setup.py CONSOLE_SCRIPTS"
            assert node.name == node.executable  # the name the parameter files and msg_docs use
            known = parameter_names(node.executable) | STANDARD_PARAMETERS
            for entry in node.parameters:
                if isinstance(entry, dict):
                    assert set(entry) <= known, f"{node.executable}: no parameter(s) {set(entry) - known}"
                    continue
                document = yaml.safe_load(share_file(entry, loaded.declared, installed).read_text())
                assert list(document) == [f"/**/{node.name}"], f"{entry} is not the parameter file of {node.name}"
                assert set(document[f"/**/{node.name}"]["ros__parameters"]) <= known
        for argument in node.arguments:
            if isinstance(argument, PathJoinSubstitution):
                share_file(argument, loaded.declared, installed)
    for include in (e for e in loaded.entities if isinstance(e, IncludeLaunchDescription)):
        included = LoadedFile(share_file(include.source.path, loaded.declared, installed))
        passed = {name for name, _ in include.launch_arguments}
        assert passed <= set(included.declared), f"{included.path.name} declares no {passed - set(included.declared)}"


def test_the_system_launch_files_run_the_mode_they_are_named_after(launch_api):
    modes = {}
    for name in ("realtime", "lockstep"):
        nodes = {n.executable: n for n in LoadedFile(REPO / "launch" / f"{name}.launch.py").nodes()}
        assert {"simulator", "inverse_dynamics", "trajectory_publisher", "rerun_viz"} <= set(nodes)
        overrides = {
            k: v for entry in nodes["simulator"].parameters if isinstance(entry, dict) for k, v in entry.items()
        }
        control = {
            k: v for entry in nodes["inverse_dynamics"].parameters if isinstance(entry, dict) for k, v in entry.items()
        }
        modes[name] = (overrides["mode"], control["trigger"])
        assert isinstance(nodes["rerun_viz"].condition, IfCondition)  # optional
    assert modes == {"realtime": ("realtime", "timer"), "lockstep": ("lockstep", "state")}


def test_the_viewer_gives_robot_state_publisher_the_platforms_urdf(launch_api):
    nodes = {n.executable: n for n in LoadedFile(REPO / "launch" / "viewer.launch.py").nodes()}
    (parameters,) = nodes["robot_state_publisher"].parameters
    description = parameters["robot_description"]
    assert description.value_type is str and description.value == robot_description(paper_platform())
    assert nodes["rviz2"].arguments[0] == "-d"
