"""package.xml declares what the code needs, so `rosdep install --from-paths` gives a working package.

The imports of the package (stewart_ros/ and launch/) must be run dependencies, those of the tests
(test/, with test/support/ and its MuJoCo model) test dependencies, each
by its rosdep key (the map below, written from rosdistro's rosdep/python.yaml and the ROS package
names). A key that rosdistro lacks ends in -pip and is defined in rosdep/stewart_ros.yaml, installing
the PyPI package that requirements.txt pins. The packages the launch files start nodes of are run
dependencies too.
"""

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parent.parent

# Python module -> rosdep key. A ROS package's key is its name.
ROS_PACKAGES = {
    "rclpy",
    "rcl_interfaces",
    "ament_index_python",
    "builtin_interfaces",
    "std_msgs",
    "sensor_msgs",
    "geometry_msgs",
    "nav_msgs",
    "trajectory_msgs",
    "rosgraph_msgs",
    "diagnostic_msgs",
    "std_srvs",
    "visualization_msgs",
    "tf2_msgs",
    "tf2_ros",
    "launch",
    "launch_ros",
}
MODULE_KEYS = {
    **{name: name for name in ROS_PACKAGES},
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "PIL": "python3-pil",
    "psutil": "python3-psutil",
    "pytest": "python3-pytest",
    "hypothesis": "python3-hypothesis",
    "numba": "python3-numba-pip",  # rosdistro's python3-numba has no Ubuntu noble package
    "llvmlite": "python3-numba-pip",  # numba's compiler, installed with it (and pinned by it)
    "rerun": "python3-rerun-sdk-pip",
    "pyarrow": "python3-rerun-sdk-pip",  # installed with rerun-sdk, which reads recordings through it
    "rosbags": "python3-rosbags-pip",
    "dask": "python3-dask-pip",
    "distributed": "python3-distributed-pip",
    "tqdm": "python3-tqdm-pip",
    "gymnasium": "python3-gymnasium-pip",
    "mujoco": "python3-mujoco-pip",
    "mcap": "python3-mcap-pip",
    "mcap_ros2": "python3-mcap-ros2-support-pip",
    "yourdfpy": "python3-yourdfpy-pip",
    "setuptools": "python3-setuptools",
    "distutils": "python3-setuptools",  # gone from the standard library in 3.12; setuptools provides it
}


def declared() -> dict[str, set[str]]:
    root = ET.parse(REPO / "package.xml").getroot()
    tags = lambda *names: {e.text.strip() for name in names for e in root.iter(name)}  # noqa: E731
    return {
        "run": tags("exec_depend", "depend"),
        "test": tags("test_depend", "depend"),
        "build": tags("build_depend", "buildtool_depend", "depend"),
    }


def imported_modules(paths) -> dict[str, set[str]]:
    """Top-level module -> the files importing it (absolute imports of modules outside the standard
    library and the project, at any depth: a lazy import inside a function counts)."""
    local = {p.stem for p in (REPO / "test").glob("*.py")} | {"stewart_ros", "support"}
    modules: dict[str, set[str]] = {}
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top not in local:
                    modules.setdefault(top, set()).add(str(path.relative_to(REPO)))
    return modules


def package_files():
    code = list((REPO / "stewart_ros").rglob("*.py"))
    tests = sorted((REPO / "test").rglob("*.py"))
    return sorted(code) + sorted((REPO / "launch").glob("*.py")), tests


def keys_of(modules: dict[str, set[str]]) -> dict[str, set[str]]:
    unknown = {m: sorted(files) for m, files in modules.items() if m not in MODULE_KEYS}
    assert not unknown, f"imports with no rosdep key in this test: {unknown}; add them here and to package.xml"
    keys: dict[str, set[str]] = {}
    for module, files in modules.items():
        keys.setdefault(MODULE_KEYS[module], set()).update(files)
    return keys


def test_run_dependencies_cover_the_package_imports():
    code, _ = package_files()
    missing = {
        key: sorted(files) for key, files in keys_of(imported_modules(code)).items() if key not in declared()["run"]
    }
    assert not missing, f"package.xml lacks <exec_depend> for {missing}"


def test_test_dependencies_cover_the_test_imports():
    _, tests = package_files()
    deps = declared()
    missing = {
        key: sorted(files)
        for key, files in keys_of(imported_modules(tests)).items()
        if key not in deps["run"] | deps["test"]
    }
    assert not missing, f"package.xml lacks <test_depend> for {missing}"


def test_the_packages_the_launch_files_start_are_run_dependencies():
    packages = set()
    for path in (REPO / "launch").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.keyword) and node.arg == "package" and isinstance(node.value, ast.Constant):
                packages.add(node.value.value)
    assert {"robot_state_publisher", "rviz2"} <= packages
    assert packages - {"stewart_ros"} <= declared()["run"]


def test_setuptools_builds_it():
    assert "python3-setuptools" in declared()["build"]


def test_every_pip_key_is_defined_with_the_pinned_package():
    definitions = yaml.safe_load((REPO / "rosdep" / "stewart_ros.yaml").read_text())
    pinned = {
        re.split(r"[=<>\[ ]", line)[0].lower()
        for line in (REPO / "requirements.txt").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    }
    used = {key for keys in declared().values() for key in keys if key.endswith("-pip")}
    assert used == set(definitions), "rosdep/stewart_ros.yaml defines exactly the -pip keys of package.xml"
    for key, platforms in definitions.items():
        assert set(platforms) >= {"debian", "ubuntu"}, key
        for platform in platforms.values():
            for package in platform["pip"]["packages"]:
                assert package.lower() in pinned, f"{key}: {package} is not pinned in requirements.txt"


def test_package_xml_has_a_url_and_the_license_file_is_apache_2():
    root = ET.parse(REPO / "package.xml").getroot()
    assert [u.text for u in root.iter("url")] and all(u.text.startswith("https://") for u in root.iter("url"))
    assert root.find("license").text == "Apache-2.0"
    text = (REPO / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    # The whole text: all nine sections of the terms and the appendix.
    for heading in (
        "1. Definitions.",
        "9. Accepting Warranty or Additional Liability.",
        "END OF TERMS AND CONDITIONS",
        "APPENDIX: How to apply the Apache License to your work.",
    ):
        assert heading in text, heading
