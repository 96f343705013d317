"""A colcon workspace for the package, as a ROS 2 user builds one: the copy of the source tree,
colcon from this environment, and an environment free of a sourced ROS or a user's colcon setup."""

import os
import pathlib
import shutil
import signal
import subprocess
import sys
import threading

PACKAGE = "stewart_ros"

# Generated or heavy things that must not be copied into the workspace.
IGNORE = shutil.ignore_patterns(
    ".git",
    ".venv",
    "build",
    "install",
    "log",
    "out",
    ".test_artifacts",
    ".pytest_cache",
    "__pycache__",
    "*.egg-info",
    "*.pyc",
)


def colcon() -> list[str]:
    """colcon from the same environment as the running interpreter."""
    exe = pathlib.Path(sys.executable).parent / "colcon"
    if exe.exists():
        return [str(exe)]
    return [sys.executable, "-c", "import sys; from colcon_core.command import main; sys.exit(main())"]


# The commands run() is running, each the leader of its process group: cancel() ends them (a build in
# a background thread must not outlive a test run stopped early, with -x or Ctrl-C).
_RUNNING: set[subprocess.Popen] = set()
_RUNNING_LOCK = threading.Lock()


def run(cmd, *, cwd, env, timeout=120, niceness: int = 0) -> subprocess.CompletedProcess:
    """cmd to completion in a process group of its own, at ``niceness`` (inherited by its children:
    a build overlapped with the tests takes only the CPU they leave idle); fails unless it exits 0."""
    # nice(1), not a preexec_fn (which is unsafe while other threads run).
    argv = (["nice", "-n", str(niceness)] if niceness else []) + [str(c) for c in cmd]
    with _RUNNING_LOCK:
        popen = subprocess.Popen(
            argv,
            cwd=cwd,
            env=env,
            text=True,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            process_group=0,
        )
        _RUNNING.add(popen)
    try:
        stdout, _ = popen.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_group(popen)
        stdout, _ = popen.communicate()
        raise AssertionError(f"{' '.join(map(str, cmd))} timed out after {timeout} s:\n{stdout}") from None
    except BaseException:  # Ctrl-C does not reach a process group of its own
        _kill_group(popen)
        raise
    finally:
        with _RUNNING_LOCK:
            _RUNNING.discard(popen)
    assert popen.returncode == 0, f"{' '.join(map(str, cmd))} exited {popen.returncode}:\n{stdout}"
    return subprocess.CompletedProcess(popen.args, popen.returncode, stdout)


def _kill_group(popen: subprocess.Popen) -> None:
    """SIGKILL the process group of popen (its own: started with process_group=0)."""
    try:
        os.killpg(popen.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def cancel() -> None:
    """Kill every command run() is running now, with its children."""
    with _RUNNING_LOCK:
        running = list(_RUNNING)
    for popen in running:
        _kill_group(popen)


def clean_env(ws: pathlib.Path) -> dict:
    """The test environment without anything that could leak a sourced ROS
    workspace or a user's colcon configuration into the build."""
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "CMAKE_PREFIX_PATH", "PYTHONPATH", "COLCON_HOME")
    }
    env["COLCON_HOME"] = str(ws / "colcon_home")
    env["COLCON_LOG_PATH"] = str(ws / "log")
    return env


def site_packages(prefix: pathlib.Path) -> pathlib.Path:
    found = sorted(prefix.glob("lib/python3*/site-packages"))
    assert found, f"no lib/python3*/site-packages under {prefix}"
    return found[0]


def build_workspace(repo_root: pathlib.Path, ws: pathlib.Path, niceness: int = 0) -> dict:
    """The package copied into ws/src and built there with colcon (``colcon build``'s default,
    isolated layout): the workspace, the copied source, the clean environment, colcon's
    identification of the package ("<name> (<type>)"), the build's output, its seconds and the
    package's install prefix. ``niceness``: the build's (run())."""
    import time

    src = ws / "src"
    shutil.copytree(repo_root, src / PACKAGE, ignore=IGNORE)
    env = clean_env(ws)
    # `colcon list` lives in colcon-package-information, which is not installed; ask colcon's own
    # package identification (what `colcon list` and `colcon build` use) instead.
    listing = run(
        [
            sys.executable,
            "-c",
            "from colcon_core.package_identification import get_package_identification_extensions, identify\n"
            f"d = identify(get_package_identification_extensions(), {str(src / PACKAGE)!r})\n"
            'print(d.name, f"({d.type})")',
        ],
        cwd=ws,
        env=env,
        niceness=niceness,
    ).stdout
    started = time.monotonic()
    # The build compiles the numba kernels (setup.py's build_py).
    build = run(
        colcon() + ["build", "--base-paths", src, "--build-base", ws / "build", "--install-base", ws / "install"],
        cwd=ws,
        env=env,
        timeout=900,
        niceness=niceness,
    ).stdout
    return {
        "ws": ws,
        "src": src / PACKAGE,
        "env": env,
        "listing": listing,
        "build": build,
        "seconds": time.monotonic() - started,
        "prefix": ws / "install" / PACKAGE,
    }
