"""Starting, watching and stopping node processes: one way for the demo, the tests and the benchmarks.

Each child gets a parent-death signal (SIGTERM), so none outlives the process that started it,
whatever ends that one. Stopping is a node's Ctrl-C (SIGINT); one that has not exited in time is
asked for its threads' stacks (SIGUSR1, which our nodes answer: stewart_ros.ros.node_main.run) before
SIGKILL, so its log says where it hung.
"""

from __future__ import annotations

import ctypes
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

NODE_MODULES = {
    "rerun_viz": "stewart_ros.ros.rerun_viz_node",
    "simulator": "stewart_ros.ros.simulator_node",
    "inverse_dynamics": "stewart_ros.ros.inverse_dynamics_node",
    "trajectory_publisher": "stewart_ros.ros.trajectory_publisher_node",
}
STACKS_GRACE_S = 1.0  # s for a hung node to write its stacks before SIGKILL


def die_with_parent() -> None:
    """preexec_fn of a child (runs between fork and exec): SIGTERM when the parent dies."""
    PR_SET_PDEATHSIG = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def parameter_text(value) -> str:
    """A parameter value as `-p NAME:=VALUE` takes it (YAML): true/false, [a, b], repr of floats."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(parameter_text(float(v)) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def node_command(name: str, parameters: dict | None = None, ros_args=(), executable=None) -> list[str]:
    """The command line of a node, as `ros2 run stewart_ros NAME --ros-args -p k:=v ...` runs it:
    `python -m <module>` (or ``executable``), then ``ros_args`` (remappings and the like)."""
    command = [str(executable)] if executable is not None else [sys.executable, "-m", NODE_MODULES[name]]
    command.append("--ros-args")
    for key, value in (parameters or {}).items():
        command += ["-p", f"{key}:={parameter_text(value)}"]
    return command + [str(a) for a in ros_args]


def start_process(command: list[str], log_path: Path, env: dict) -> subprocess.Popen:
    """A child with its output (stdout and stderr) in log_path."""
    with open(log_path, "w") as log:
        return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env, preexec_fn=die_with_parent)


def start_node(name: str, parameters: dict, log_path: Path, env: dict, ros_args=()) -> subprocess.Popen:
    """A node as its own process (node_command), output in log_path."""
    return start_process(node_command(name, parameters, ros_args), log_path, env)


def stop_processes(processes: list[subprocess.Popen], timeout: float = 10.0) -> list[int]:
    """SIGINT (a node's Ctrl-C), then kill_with_stacks what has not exited within the timeout; the
    exit codes."""
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    codes = []
    for process in processes:
        try:
            codes.append(process.wait(max(deadline - time.monotonic(), 0.1)))
        except subprocess.TimeoutExpired:
            codes.append(kill_with_stacks(process))
    return codes


def kill_with_stacks(process: subprocess.Popen) -> int:
    """SIGKILL a process that did not stop, first asking it for its threads' stacks (SIGUSR1).
    Returns -SIGKILL (or the exit code, had it exited meanwhile)."""
    if process.poll() is None:
        process.send_signal(signal.SIGUSR1)
        try:
            return process.wait(STACKS_GRACE_S)  # a process without the handler dies of SIGUSR1
        except subprocess.TimeoutExpired:
            process.kill()
    return process.wait()


def ros_environment(log_dir: Path, domain_id: int | None = None) -> dict:
    """This process's environment for children: their own ROS graph on loopback, logs in log_dir.
    A ROS_DOMAIN_ID already set (or ``domain_id``) is kept; otherwise a random one keeps the children
    away from other ROS graphs."""
    env = dict(os.environ)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 101)))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_LOG_DIR"] = str(log_dir)
    env["PYTHONUNBUFFERED"] = "1"
    return env
