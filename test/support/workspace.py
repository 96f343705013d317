"""A colcon workspace for the package, as a ROS 2 user builds one: the copy of the source tree,
colcon from this environment, and an environment free of a sourced ROS or a user's colcon setup."""
import os
import pathlib
import shutil
import subprocess
import sys

PACKAGE = 'stewart_ros'

# Generated or heavy things that must not be copied into the workspace.
IGNORE = shutil.ignore_patterns(
    '.git', '.venv', 'build', 'install', 'log', 'out', '.test_artifacts',
    '.pytest_cache', '__pycache__', '*.egg-info', '*.pyc')


def colcon() -> list[str]:
    """colcon from the same environment as the running interpreter."""
    exe = pathlib.Path(sys.executable).parent / 'colcon'
    if exe.exists():
        return [str(exe)]
    return [sys.executable, '-c',
            'import sys; from colcon_core.command import main; sys.exit(main())']


def run(cmd, *, cwd, env, timeout=120) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, text=True,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          timeout=timeout)
    assert proc.returncode == 0, (
        f'{" ".join(map(str, cmd))} exited {proc.returncode}:\n{proc.stdout}')
    return proc


def clean_env(ws: pathlib.Path) -> dict:
    """The test environment without anything that could leak a sourced ROS
    workspace or a user's colcon configuration into the build."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH',
                        'CMAKE_PREFIX_PATH', 'PYTHONPATH', 'COLCON_HOME')}
    env['COLCON_HOME'] = str(ws / 'colcon_home')
    env['COLCON_LOG_PATH'] = str(ws / 'log')
    return env


def site_packages(prefix: pathlib.Path) -> pathlib.Path:
    found = sorted(prefix.glob('lib/python3*/site-packages'))
    assert found, f'no lib/python3*/site-packages under {prefix}'
    return found[0]
