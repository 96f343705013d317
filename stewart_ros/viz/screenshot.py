"""A screenshot of a Rerun recording as a person sees it: the web viewer of ``rerun --serve-web`` on
127.0.0.1 opening the .rrd (served over HTTP on loopback), in headless Chromium (Debian's, driven
by playwright-core; WebGL through SwiftShader). Taken once the viewer has loaded the whole
recording and its time cursor is at the end (tools/browser/screenshot.js). Needs ``make browser``
(installs chromium and tools/browser/node_modules)."""

from __future__ import annotations

import http.server
import json
import os
import shutil
import subprocess
import tempfile
import threading
import urllib.parse
from pathlib import Path
from typing import NamedTuple

from stewart_ros.viz.server import free_port, rerun_executable, start_rerun_server, stop_rerun_server, wait_for_port

TIMELINE = "sim_time"
BROWSER_ENV = "STEWART_ROS_BROWSER"  # a directory with screenshot.js and node_modules/playwright-core


class ScreenshotError(RuntimeError):
    pass


class BrowserMissing(ScreenshotError):
    """node or playwright-core is not installed: no screenshot, and nothing wrong with the run."""


def browser_directory() -> Path:
    """Where screenshot.js and its node_modules are: $STEWART_ROS_BROWSER, else the source tree's
    tools/browser (`make browser`), else the installed share/stewart_ros/browser (`npm ci` there).
    BrowserMissing names them when none has node and playwright-core."""
    from stewart_ros.resources import share_path

    candidates = [Path(os.environ[BROWSER_ENV])] if os.environ.get(BROWSER_ENV) else []
    candidates.append(Path(__file__).resolve().parents[2] / "tools" / "browser")
    try:
        candidates.append(share_path("browser"))
    except FileNotFoundError:
        pass
    if shutil.which("node") is not None:
        for directory in candidates:
            if (directory / "screenshot.js").is_file() and (directory / "node_modules" / "playwright-core").is_dir():
                return directory
    raise BrowserMissing(
        f"node and playwright-core are needed (looked in {', '.join(map(str, candidates))}): run "
        f"`make browser` in the source tree, or `npm ci` in the installed share/stewart_ros/browser, "
        f"or set {BROWSER_ENV} to a directory with screenshot.js and node_modules"
    )


class Screenshot(NamedTuple):
    path: Path
    state: dict  # what the viewer reported when the screenshot was taken (see screenshot.js)


def end_of_recording_ns(rrd: Path) -> int:
    """The last time on the sim_time timeline of the recording in rrd (ns)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    from rerun.chunk import RrdReader

    end = None
    for chunk in RrdReader(rrd).stream():
        if not chunk.is_static and TIMELINE in chunk.timeline_names:
            times = chunk.to_record_batch().column(TIMELINE).cast(pa.int64())
            last = pc.max(times).as_py()
            end = last if end is None or (last is not None and last > end) else end
    if end is None:
        raise ScreenshotError(f"{rrd}: no data on the {TIMELINE} timeline")
    return int(end)


class _FileServer:
    """One file over HTTP on 127.0.0.1, to the viewer page of another port (hence the CORS header)."""

    def __init__(self, path: Path):
        data = Path(path).read_bytes()

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 (the http.server name)
                if self.path.split("?")[0] != "/recording.rrd":
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Type", "application/octet-stream")
                self.send_header("Content-Length", str(len(data)))
                self.send_header("Access-Control-Allow-Origin", "*")
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args):  # quiet
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/recording.rrd"
        self.thread = threading.Thread(target=self.server.serve_forever, name="rrd file server", daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
        self.thread.join()


def screenshot_rrd(
    rrd: Path, out_png: Path, timeout: float = 240.0, width: int = 1600, height: int = 900
) -> Screenshot:
    """Open rrd in the web viewer on loopback, wait (up to timeout s) until it has loaded the whole
    recording and shows its end, and save a screenshot to out_png."""
    tools = browser_directory()
    node = shutil.which("node")
    end_ns = end_of_recording_ns(rrd)
    rerun = rerun_executable()
    subprocess.run([rerun, "analytics", "disable"], capture_output=True, timeout=30)  # no phoning home
    web_port, grpc_port = free_port(), free_port()
    files = _FileServer(rrd)
    server = start_rerun_server(["--web-viewer-port", str(web_port), "--port", str(grpc_port)])
    try:
        if not wait_for_port(web_port, 30.0):
            raise ScreenshotError("rerun --serve-web did not start")
        url = f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(files.url, safe='')}&renderer=webgl"
        out_png = Path(out_png)
        out_png.parent.mkdir(parents=True, exist_ok=True)
        out_png.unlink(missing_ok=True)
        with tempfile.TemporaryDirectory() as folder:
            state_path = Path(folder) / "state.json"
            result = subprocess.run(
                [
                    node,
                    str(tools / "screenshot.js"),
                    url,
                    str(out_png),
                    "--end-ns",
                    str(end_ns),
                    "--state",
                    str(state_path),
                    "--timeout-ms",
                    str(int(timeout * 1e3)),
                    "--width",
                    str(width),
                    "--height",
                    str(height),
                ],
                capture_output=True,
                text=True,
                timeout=timeout + 180,
            )
            if result.returncode != 0 or not out_png.exists() or not state_path.exists():
                raise ScreenshotError(f"the browser failed: {result.stderr[-3000:]}")
            return Screenshot(out_png, json.loads(state_path.read_text()))
    finally:
        stop_rerun_server(server)
        files.close()
