"""The code keeps the lint settings of ruff.toml (pyflakes, pycodestyle, import order, bugbear): a
finding fails the tests, with ruff's own report. `ruff check --fix .` repairs most of them."""

import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent


def test_ruff_finds_nothing():
    done = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", str(REPO_ROOT)],
                          capture_output=True, text=True, cwd=REPO_ROOT, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
