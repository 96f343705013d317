"""Output files written whole or not at all: a temporary file beside the target, renamed over it,
with the permissions any new file gets. No ROS import.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def temporary_beside(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(descriptor)
    return Path(name)


def publish_file(temporary: Path, path: Path) -> None:
    """Give the file the permissions any new file gets (mkstemp makes it 0600) and rename it."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(temporary, 0o666 & ~umask)
    os.replace(temporary, path)


def write_bytes_atomically(path: Path, data: bytes) -> None:
    temporary = temporary_beside(path)
    try:
        temporary.write_bytes(data)
        publish_file(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
