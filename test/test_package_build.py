"""Build stewart_ros with colcon, as a ROS 2 user would, and check the result.

This catches packaging mistakes that plain pytest on the source tree cannot:
colcon treating the package as plain python (e.g. an invalid maintainer
e-mail in package.xml), a missing ament index marker, data files not
installed, or executables not where `ros2 run` looks for them.
"""

import os
import pathlib
import sys
import time

import pytest

from support.workspace import PACKAGE
from support.workspace import run as _run
from support.workspace import site_packages as _site_packages


def _declared_console_scripts(src: pathlib.Path, env: dict) -> list[str]:
    """Names of the console_scripts declared in setup.py, read the way
    setuptools reads them (setup.py executed up to setup())."""
    code = (
        "import setuptools, sys\n"
        "from distutils.core import run_setup\n"
        'dist = run_setup("setup.py", stop_after="init")\n'
        'eps = (dist.entry_points or {}).get("console_scripts", [])\n'
        'print("\\n".join(e.split("=")[0].strip() for e in eps))\n'
    )
    out = _run([sys.executable, "-c", code], cwd=src, env=env).stdout
    return [line for line in out.splitlines() if line.strip()]


@pytest.fixture(scope="module")
def colcon_build(colcon_workspace):
    """The run's colcon workspace (conftest.colcon_workspace: built once, shared with test_ros_system)."""
    return colcon_workspace


def test_colcon_identifies_ament_python_package(colcon_build):
    assert colcon_build["listing"].split() == [PACKAGE, "(ros.ament_python)"], (
        "colcon does not see stewart_ros as ros.ament_python (an invalid "
        "package.xml, e.g. a malformed maintainer e-mail, makes it fall back "
        "to plain python):\n" + colcon_build["listing"]
    )
    assert f"Finished <<< {PACKAGE}" in colcon_build["build"], colcon_build["build"]


def test_install_layout(colcon_build):
    prefix = colcon_build["prefix"]
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    assert marker.is_file(), f"ament index marker missing: {marker}"
    share = prefix / "share" / PACKAGE
    assert (share / "package.xml").is_file()
    assert (share / "config").is_dir()
    for cfg in (colcon_build["src"] / "config").glob("*.yaml"):
        assert (share / "config" / cfg.name).is_file(), f"{cfg.name} not installed"
    # Where `ros2 launch stewart_ros <file>` and the viewer's -d look.
    # The screenshot script, for `stewart-ros demo` from an install (npm ci there adds its modules).
    assert (share / "browser" / "screenshot.js").is_file() and (share / "browser" / "package-lock.json").is_file()
    for folder, pattern in (("launch", "*.launch.py"), ("rviz", "*.rviz")):
        sources = sorted(p.name for p in (colcon_build["src"] / folder).glob(pattern))
        assert sources and sorted(p.name for p in (share / folder).glob(pattern)) == sources, folder

    scripts = _declared_console_scripts(colcon_build["src"], colcon_build["env"])
    assert "stewart-ros" in scripts, scripts
    for name in scripts:
        exe = prefix / "lib" / PACKAGE / name
        assert exe.is_file() and os.access(exe, os.X_OK), (
            f"console script {name!r} not installed as {exe} (where ros2 run looks); check setup.cfg install_scripts"
        )


def test_executable_runs_like_ros2_run(colcon_build):
    ws, prefix = colcon_build["ws"], colcon_build["prefix"]
    env = dict(colcon_build["env"])
    # What `source install/setup.bash` would set for this package.
    env["AMENT_PREFIX_PATH"] = str(prefix)
    env["PYTHONPATH"] = str(_site_packages(prefix))

    # ros2 run resolves the package's prefix through the ament index.
    found = _run(
        [
            sys.executable,
            "-c",
            f"from ament_index_python.packages import get_package_prefix;print(get_package_prefix({PACKAGE!r}))",
        ],
        cwd=ws,
        env=env,
    ).stdout.strip()
    assert pathlib.Path(found) == prefix

    # The installed copy, not the source tree or an editable install, is used.
    imported = _run(
        [sys.executable, "-c", f"import {PACKAGE}; print({PACKAGE}.__file__)"], cwd=ws, env=env
    ).stdout.strip()
    assert pathlib.Path(imported).is_relative_to(prefix), imported

    exe = pathlib.Path(found) / "lib" / PACKAGE / "stewart-ros"
    out = _run([exe, "--help"], cwd=ws, env=env, timeout=60).stdout
    assert "usage" in out.lower(), out


def test_share_path_prefers_installed_data(colcon_build):
    ws, prefix = colcon_build["ws"], colcon_build["prefix"]
    env = dict(colcon_build["env"])
    env["AMENT_PREFIX_PATH"] = str(prefix)
    env["PYTHONPATH"] = str(_site_packages(prefix))
    out = _run(
        [sys.executable, "-c", 'from stewart_ros.resources import share_path;print(share_path("package.xml"))'],
        cwd=ws,
        env=env,
    ).stdout.strip()
    assert pathlib.Path(out) == prefix / "share" / PACKAGE / "package.xml"


def test_the_first_start_after_colcon_build_loads_every_kernel_from_the_cache(colcon_build, tmp_path):
    """A fresh `colcon build` leaves the numba kernels compiled in the install tree (setup.py's build
    step): the first start of the simulator and the inverse-dynamics node loads every kernel from
    that cache and compiles none (numba's dispatcher statistics, as each node logs them), and the
    first platform/pose comes within seconds. The time goes in the output: discovery alone takes
    0-3 s here, and the machine's speed changes from day to day."""
    import re

    from geometry_msgs.msg import PoseStamped

    from stewart_ros import processes
    from stewart_ros.ros.session import Session
    from stewart_ros.ros.topics import STATE_QOS

    prefix = colcon_build["prefix"]
    site = _site_packages(prefix)
    cached = sorted(p.relative_to(site) for p in site.glob(f"{PACKAGE}/*/__pycache__/*.nbi"))
    assert cached, f"no numba cache index in the install tree {site}:\n{colcon_build['build'][-3000:]}"
    env = processes.ros_environment(tmp_path / "ros_log")
    env.update(AMENT_PREFIX_PATH=str(prefix), PYTHONPATH=str(site))
    env.pop("NUMBA_CACHE_DIR", None)
    session = Session("first_start_probe", environment=env)
    poses = []
    session.node.create_subscription(PoseStamped, "platform/pose", lambda m: poses.append(time.monotonic()), STATE_QOS)
    started = time.monotonic()
    nodes = {
        name: processes.start_process([str(prefix / "lib" / PACKAGE / name)], tmp_path / f"{name}.log", env)
        for name in ("simulator", "inverse_dynamics")
    }
    try:
        logs = {name: tmp_path / f"{name}.log" for name in nodes}

        def reported() -> bool:
            return all("numba kernels:" in path.read_text() for path in logs.values())

        session.spin_until(lambda: poses and reported() or any(p.poll() is not None for p in nodes.values()), 120)
    finally:
        codes = processes.stop_processes(list(nodes.values()))
        session.close()
    text = {name: path.read_text() for name, path in logs.items()}
    assert poses, f"no platform/pose within 120 s of the start; logs:\n{text}"
    print(f"\nfirst platform/pose {poses[0] - started:.2f} s after starting the nodes from a fresh colcon build")
    for name, log in text.items():
        found = re.search(r"numba kernels: (\d+) loaded from the cache, (\d+) compiled, in ([\d.]+) s", log)
        assert found, f"{name} did not report its kernels:\n{log}"
        loaded, compiled, seconds = int(found[1]), int(found[2]), float(found[3])
        print(f"{name}: {loaded} kernels loaded from the cache, {compiled} compiled, in {seconds:.1f} s")
        assert compiled == 0 and loaded > 0, f"{name} compiled kernels at its first start:\n{log}"
    assert codes == [0, 0], text
