"""The test tiers: which tests start rclpy or a process (the ``dds`` tier), read from their code.

A test is in the ``dds`` tier when its function, one of its fixtures, or a function or class either
of them uses (followed through the test modules, ``ros_helpers`` and ``test/support``) names rclpy,
``subprocess``/``multiprocessing``, or a session of ``stewart_ros.ros.session``. Everything else is
the fast tier (``make test-fast``: ``-m "not dds"``). What this reading cannot see (a package
function that starts a process) is caught at run time: in the fast tier, starting rclpy or a
process fails the test with a message that names it (``guard_fast_tier``).
"""

from __future__ import annotations

import ast
import functools
import subprocess
from pathlib import Path

TEST_DIR = Path(__file__).resolve().parent.parent

# Modules whose use puts a test in the dds tier; and names that do so wherever they come from.
STARTING_MODULES = (
    "rclpy",
    "subprocess",
    "multiprocessing",
    "dask",
    "distributed",
    "stewart_ros.ros.session",
    "stewart_ros.ros.node_main",
    "stewart_ros.apps.demo",
)
# Names that start one wherever they come from; with the package's functions that start processes
# (a Dask cluster: a thread of its own would wait for ever on the refused worker).
STARTING_NAMES = frozenset(
    {"Popen", "run_command", "run_commands", "NodeProcess", "Processes", "RosSession", "open_cluster"}
)


class _Module:
    """One source file: what each top-level name refers to, and where its imports come from."""

    def __init__(self, path: Path):
        tree = ast.parse(path.read_text(), str(path))
        self.imports: dict[str, tuple[str, str | None]] = {}  # local name -> (module, name in it)
        self.uses: dict[str, set[str]] = {}  # top-level function or class -> the names it mentions
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    self.imports[(alias.asname or alias.name).split(".")[0]] = (alias.name, None)
            elif isinstance(node, ast.ImportFrom) and node.module:
                for alias in node.names:
                    self.imports[alias.asname or alias.name] = (node.module, alias.name)
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                self.uses[node.name] = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)} | {
                    n.attr for n in ast.walk(node) if isinstance(n, ast.Attribute)
                }


@functools.cache
def _module(path: Path) -> _Module:
    return _Module(path)


def _local_file(module: str) -> Path | None:
    """The file of a module of the test directory (``ros_helpers``, ``support.golden``), else None."""
    candidate = TEST_DIR.joinpath(*module.split(".")).with_suffix(".py")
    return candidate if candidate.is_file() else None


_IN_PROGRESS: set[tuple[Path, str]] = set()


@functools.cache
def starts_processes(path: Path, name: str) -> bool:
    """Whether the top-level function or class ``name`` of the file ``path`` starts rclpy or a
    process, directly or through what it uses."""
    if name in STARTING_NAMES:
        return True
    module = _module(path)
    if name in module.imports:
        source, original = module.imports[name]
        full = f"{source}.{original}" if original else source
        if full.startswith(STARTING_MODULES) or (original or "") in STARTING_NAMES:
            return True
        local = _local_file(source)
        return local is not None and original is not None and starts_processes(local, original)
    key = (path, name)
    if key in _IN_PROGRESS:  # a cycle: what the rest of it uses decides
        return False
    _IN_PROGRESS.add(key)
    try:
        uses = module.uses.get(name, set())
        # A module of the test directory imported whole (``from support import golden``): what of it is used.
        modules = [
            _local_file(module.imports[u][0] + "." + module.imports[u][1])
            for u in uses
            if u in module.imports and module.imports[u][1] is not None
        ]
        if any(m is not None and any(starts_processes(m, attribute) for attribute in uses) for m in modules):
            return True
        return any(used != name and starts_processes(path, used) for used in uses)
    finally:
        _IN_PROGRESS.discard(key)


def in_dds_tier(item) -> bool:
    """Whether a collected pytest item starts rclpy or a process (its function or a fixture of it)."""
    function = getattr(item, "function", None)
    if function is None:
        return False
    path = Path(item.path)
    owner = item.cls.__name__ if getattr(item, "cls", None) is not None else function.__name__
    if starts_processes(path, owner):
        return True
    for definitions in item._fixtureinfo.name2fixturedefs.values():
        for definition in definitions:
            code = getattr(definition.func, "__code__", None)
            if code is None:
                continue
            fixture_path = Path(code.co_filename)
            if fixture_path.is_relative_to(TEST_DIR) and starts_processes(fixture_path, definition.func.__name__):
                return True
    return False


class FastTierViolation(RuntimeError):
    """A test of the fast tier started rclpy or a process."""


def guard_fast_tier() -> None:
    """In the fast tier, starting rclpy or a process raises: the reading above missed a test, which
    then says so instead of slowing the tier down."""
    import rclpy

    def refuse(what: str):
        def refused(*args, **kwargs):
            raise FastTierViolation(
                f"this test {what} but is in the fast tier: what it calls starts it where test/support/tiers.py "
                "cannot see; add the name it calls to STARTING_NAMES there"
            )

        return refused

    rclpy.init = refuse("starts rclpy")
    subprocess.Popen.__init__ = refuse("starts a process")
