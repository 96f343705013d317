"""The code keeps the settings of ruff.toml and setup.cfg: its layout is `ruff format`'s, its lint
(pyflakes, pycodestyle, import order, bugbear) finds nothing, and mypy finds nothing in the cores
(model/, sim/). Each fails the tests with the tool's own report; `ruff format .` and
`ruff check --fix .` repair most findings."""

import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent


def _ruff(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ruff", *args, "--no-cache", str(REPO_ROOT)],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
        timeout=300,
    )


def test_ruff_finds_nothing():
    done = _ruff("check", "--output-format", "concise")
    assert done.returncode == 0, done.stdout + done.stderr


def test_code_is_formatted():
    done = _ruff("format", "--check")
    assert done.returncode == 0, "run `ruff format .`:\n" + done.stdout + done.stderr


def test_mypy_finds_nothing_in_the_cores():
    """mypy over the files setup.cfg's [mypy] names (model/ and sim/)."""
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", "setup.cfg"],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout + done.stderr
