"""The Rerun viewer as a server on loopback: the ``rerun`` executable, ``rerun --serve-web`` in a
process group of its own (started and stopped whole), and the free ports it is given."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return True
        time.sleep(0.1)
    return False


def rerun_executable() -> str:
    candidate = Path(sys.executable).with_name("rerun")
    return str(candidate) if candidate.exists() else (shutil.which("rerun") or "rerun")


def start_rerun_server(arguments: list[str]) -> subprocess.Popen:
    """``rerun --serve-web`` bound to 127.0.0.1, in a process group of its own: the ``rerun`` on PATH
    is a Python wrapper that runs the viewer binary as a child, and only the group takes both down."""
    return subprocess.Popen(
        [rerun_executable(), "--serve-web", "--bind", "127.0.0.1", *arguments],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def stop_rerun_server(server: subprocess.Popen) -> None:
    """SIGTERM the server's process group, and return once every process of it is gone (SIGKILL
    after 5 s): the wrapper exits before the viewer binary it started has finished exiting."""
    try:
        os.killpg(server.pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and (server.poll() is None or _live_group_members(server.pid)):
        time.sleep(0.02)
    if server.poll() is None or _live_group_members(server.pid):
        try:
            os.killpg(server.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        server.wait()
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and _live_group_members(server.pid):
            time.sleep(0.02)


def _live_group_members(group: int) -> list[int]:
    """PIDs of the processes of a process group that are not zombies (from /proc/PID/stat)."""
    members = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue  # gone meanwhile
        state, process_group = fields[0], int(fields[2])
        if process_group == group and state not in ("Z", "X"):
            members.append(int(stat.parent.name))
    return members
