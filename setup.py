"""Build script of the stewart_ros ament_python package."""

import importlib.util
import os
import subprocess
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

PACKAGE_NAME = "stewart_ros"

# Every executable of the package, in one place.  colcon installs each of
# them into lib/stewart_ros/ (see setup.cfg), where `ros2 run stewart_ros
# <name>` looks.  Add new nodes here, e.g.
#     'simulator = stewart_ros.ros.simulator_node:main',
CONSOLE_SCRIPTS = [
    "stewart-ros = stewart_ros.apps.cli:main",
    "simulator = stewart_ros.ros.simulator_node:main",
    "inverse_dynamics = stewart_ros.ros.inverse_dynamics_node:main",
    "trajectory_publisher = stewart_ros.ros.trajectory_publisher_node:main",
    "rerun_viz = stewart_ros.ros.rerun_viz_node:main",
]


class BuildPyWithKernels(build_py):
    """build_py, then the numba kernels compiled into the built package's __pycache__ dirs, which
    `install` (colcon build's `setup.py ... build install`) and a wheel (pip) copy along with the
    sources: the first start of a node then loads them (~1 s) instead of compiling them (~25-40 s).

    numba keys its cache on each source's content and on this machine's CPU, so the cache made
    here serves wherever the built files are installed on this machine. Skipped (with a note) where
    numba is not importable, as in pip's isolated build environment: the nodes then compile at
    their first start, and say so. STEWART_ROS_BUILD_KERNELS=0 skips it too."""

    def run(self) -> None:
        super().run()
        # An editable install (make venv, pip -e) runs from the source tree, where `make venv` warms it.
        if (
            os.environ.get("STEWART_ROS_BUILD_KERNELS", "1") == "0"
            or self.dry_run
            or getattr(self, "editable_mode", False)
        ):
            return
        missing = [m for m in ("numba", "numpy", "yaml") if importlib.util.find_spec(m) is None]
        if missing:
            print(
                f"stewart_ros: numba kernels not compiled at build time ({', '.join(missing)} not importable "
                "here); the nodes compile them at their first start, or run "
                "`python -m stewart_ros.apps.warmup` once after installing",
                file=sys.stderr,
            )
            return
        build_lib = os.path.abspath(self.build_lib)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([build_lib, *filter(None, [os.environ.get("PYTHONPATH")])]))
        env.pop("NUMBA_CACHE_DIR", None)  # the cache goes next to the built sources
        print(f"stewart_ros: compiling the numba kernels into {build_lib} (~25-40 s the first time)")
        subprocess.run(
            [
                sys.executable,
                "-m",
                "stewart_ros.apps.warmup",
                os.path.abspath(os.path.join("config", "paper_platform.yaml")),
            ],
            cwd=build_lib,
            env=env,
            check=True,
        )


setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE_NAME]),
        ("share/" + PACKAGE_NAME, ["package.xml"]),
        ("share/" + PACKAGE_NAME + "/config", sorted(glob("config/*.yaml"))),
        ("share/" + PACKAGE_NAME + "/msg_docs", sorted(glob("msg_docs/*.md"))),
        ("share/" + PACKAGE_NAME + "/launch", sorted(glob("launch/*.launch.py"))),
        ("share/" + PACKAGE_NAME + "/rviz", sorted(glob("rviz/*.rviz"))),
        # The screenshot script, installed without its node_modules (`npm ci` there fetches them).
        (
            "share/" + PACKAGE_NAME + "/browser",
            ["tools/browser/screenshot.js", "tools/browser/package.json", "tools/browser/package-lock.json"],
        ),
    ],
    install_requires=[
        "numpy",
        "numba",
        "scipy",
        "pyyaml",
        "matplotlib",
        "rerun-sdk",
        "rosbags",
        "dask",
        "distributed",
        "tqdm",
        "gymnasium",
    ],
    # setuptools ignores tests_require; `pip install .[test]` uses this.
    extras_require={"test": ["pytest", "hypothesis", "mujoco", "mcap", "mcap-ros2-support", "psutil", "yourdfpy"]},
    zip_safe=True,
    maintainer="Stewart ROS maintainers",
    maintainer_email="maintainers@stewart-ros.org",
    description="Simulation of a Stewart platform with ROS 2 nodes.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": CONSOLE_SCRIPTS,
        # The environment-plugin group of gym 0.22+ and gymnasium before 1.0 (gymnasium 1.x does not read
        # it: `import stewart_ros.envs`, or make("stewart_ros.envs:stewart_ros/Track-v0"), registers them).
        "gymnasium.envs": ["stewart_ros = stewart_ros.envs.registration:register_envs"],
    },
    cmdclass={"build_py": BuildPyWithKernels},
)
