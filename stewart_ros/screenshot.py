"""A screenshot of a Rerun recording as a person sees it: the recording served by ``rerun --serve-web``
on 127.0.0.1, opened in headless Chromium (Debian's, driven by playwright-core; WebGL through
SwiftShader). Needs ``make browser`` (installs chromium and tools/browser/node_modules)."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
from pathlib import Path

TOOLS = Path(__file__).resolve().parent.parent / "tools" / "browser"


class ScreenshotError(RuntimeError):
    pass


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, timeout: float) -> bool:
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


def screenshot_rrd(rrd: Path, out_png: Path, wait_ms: int = 15000, width: int = 1600, height: int = 900) -> Path:
    """Serve rrd to the web viewer on loopback and save a screenshot of it to out_png."""
    node = shutil.which("node")
    if node is None or not (TOOLS / "node_modules" / "playwright-core").exists():
        raise ScreenshotError(f"node and {TOOLS}/node_modules/playwright-core are needed: run `make browser`")
    rerun = rerun_executable()
    subprocess.run([rerun, "analytics", "disable"], capture_output=True, timeout=30)  # no phoning home
    web_port, grpc_port = _free_port(), _free_port()
    server = start_rerun_server(["--web-viewer-port", str(web_port), "--port", str(grpc_port), str(rrd)])
    try:
        if not _wait_for_port(web_port, 30.0):
            raise ScreenshotError("rerun --serve-web did not start")
        proxy = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
        url = f"http://127.0.0.1:{web_port}/?url={proxy}&renderer=webgl"
        out_png = Path(out_png)
        out_png.parent.mkdir(parents=True, exist_ok=True)
        result = subprocess.run(
            [node, str(TOOLS / "screenshot.js"), url, str(out_png), "--wait-ms", str(wait_ms),
             "--width", str(width), "--height", str(height)],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        if result.returncode != 0 or not out_png.exists():
            raise ScreenshotError(f"the browser failed: {result.stderr[-2000:]}")
        return out_png
    finally:
        stop_rerun_server(server)


def start_rerun_server(arguments: list[str]) -> subprocess.Popen:
    """``rerun --serve-web`` bound to 127.0.0.1, in a process group of its own: the ``rerun`` on PATH
    is a Python wrapper that runs the viewer binary as a child, and only the group takes both down."""
    return subprocess.Popen([rerun_executable(), "--serve-web", "--bind", "127.0.0.1", *arguments],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip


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
