"""Locate the package's installed data files (config/, msg_docs/, package.xml).

The same code runs from a colcon install (data under
``<prefix>/share/stewart_ros``), from a pip install into a venv (data under
``sys.prefix/share/stewart_ros``) and from a source checkout or editable
install (data next to the ``stewart_ros`` package directory).
"""

from __future__ import annotations

import pathlib
import sys

PACKAGE_NAME = "stewart_ros"


def _candidate_roots() -> tuple[list[tuple[str, pathlib.Path]], list[str]]:
    """Return (description, directory) pairs, most authoritative first,
    and notes on the locations that could not be consulted."""
    roots: list[tuple[str, pathlib.Path]] = []
    skipped: list[str] = []
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        skipped.append("ament index (ament_index_python not importable)")
    else:
        try:
            roots.append(("ament index share directory", pathlib.Path(get_package_share_directory(PACKAGE_NAME))))
        except (LookupError, OSError, ValueError) as exc:
            # PackageNotFoundError is a KeyError; an unset AMENT_PREFIX_PATH
            # (a plain venv) gives OSError.
            skipped.append(f"ament index ({exc})")
    roots.append(("sys.prefix share directory", pathlib.Path(sys.prefix) / "share" / PACKAGE_NAME))
    roots.append(("source tree", pathlib.Path(__file__).resolve().parent.parent))
    return roots, skipped


def share_path(*parts: str) -> pathlib.Path:
    """Return the path of an installed data file of stewart_ros.

    ``share_path('config', 'paper_platform.yaml')`` gives the first existing
    ``<root>/config/paper_platform.yaml`` among: the ament index share
    directory (if ament_index_python is importable and knows the package),
    ``sys.prefix/share/stewart_ros``, and the source tree.  With no parts it
    returns the first root that exists.

    Raises FileNotFoundError naming every location looked in.
    """
    roots, looked = _candidate_roots()
    for description, root in roots:
        candidate = root.joinpath(*parts)
        if candidate.exists():
            return candidate
        looked.append(f"{candidate} ({description})")
    what = "/".join(parts) if parts else "share directory"
    raise FileNotFoundError(f"{PACKAGE_NAME}: {what} not found; looked in: " + "; ".join(looked))
