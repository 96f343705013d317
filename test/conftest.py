"""Test-run isolation for stewart_ros.

Set at import time (before any test module imports rclpy, and inherited by
every subprocess a test starts):

* ROS_DOMAIN_ID: a per-run value in 1..101 (from the pid), so concurrent
  test runs on one machine do not see each other's nodes; the value of
  STEWART_ROS_TEST_DOMAIN_ID when set.  A ROS_DOMAIN_ID already in the
  environment is replaced: a user's graph must not see the tests'.
* ROS_LOG_DIR: inside the work tree (.test_artifacts/ros_log), not ~/.ros.
* ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: DDS discovery stays on loopback.
"""

import os
import pathlib
import threading
import time

import pytest

REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent
ARTIFACTS = REPO_ROOT / ".test_artifacts"

if "STEWART_ROS_TEST_DOMAIN_ID" in os.environ:
    # Lets a caller pin the domain explicitly without touching ROS_DOMAIN_ID.
    os.environ["ROS_DOMAIN_ID"] = os.environ["STEWART_ROS_TEST_DOMAIN_ID"]
else:
    # 1..101: valid for any DDS implementation (0 is the default domain that
    # everything else on the machine uses).
    os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 101)
os.environ["ROS_LOG_DIR"] = str(ARTIFACTS / "ros_log")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.makedirs(os.environ["ROS_LOG_DIR"], exist_ok=True)


@pytest.fixture(scope="session")
def repo_root() -> pathlib.Path:
    """Root of the source tree (the directory holding package.xml)."""
    return REPO_ROOT


COLCON_BUILD_NICENESS = 10  # the build overlapped with the tests takes the CPU they leave idle


class _Background:
    """A call run in a thread of its own from now on: result() waits for it, and returns what it
    returned or raises what it raised."""

    def __init__(self, function, *args, **kwargs):
        self._outcome: dict = {}

        def target():
            try:
                self._outcome["value"] = function(*args, **kwargs)
            except BaseException as error:  # handed to result(), in the test that needs it
                self._outcome["error"] = error

        self._thread = threading.Thread(target=target, name=f"background {function.__name__}", daemon=True)
        self._thread.start()

    def wait(self) -> None:
        self._thread.join()

    def result(self):
        self.wait()
        if "error" in self._outcome:
            raise self._outcome["error"]
        return self._outcome["value"]

    def running(self) -> bool:
        return self._thread.is_alive()


_COLCON_BUILD = pytest.StashKey[_Background]()


@pytest.hookimpl(tryfirst=True)
def pytest_runtestloop(session):
    """Start the colcon build of colcon_workspace before the first test, when a selected test uses it,
    in the background at a lower priority: it takes 1.5-3 min of one core, and the tests before the
    first that needs it (alphabetically, test_package_build) spend much of their time waiting on DDS
    discovery and node processes. (A hook, not an autouse fixture: support/tiers.py would put every
    test that has the fixture in the dds tier.)"""
    if session.config.option.collectonly or not any(
        "colcon_workspace" in getattr(item, "fixturenames", ()) for item in session.items
    ):
        return None
    from support import workspace

    ws = session.config._tmp_path_factory.mktemp("colcon_ws")  # what the tmp_path_factory fixture gives
    session.config.stash[_COLCON_BUILD] = _Background(workspace.build_workspace, REPO_ROOT, ws, COLCON_BUILD_NICENESS)
    return None


def pytest_sessionfinish(session):
    """A build still running when the run stops before a test needed it (-x, Ctrl-C) is killed."""
    build = session.config.stash.get(_COLCON_BUILD, None)
    if build is not None and build.running():
        from support import workspace

        workspace.cancel()
        build.wait()


@pytest.fixture(scope="session")
def colcon_workspace(pytestconfig, tmp_path_factory):
    """stewart_ros built with colcon into a fresh workspace, once for the whole run (started in the
    background by pytest_runtestloop, else here): the packaging tests and the system tests of the built
    executables share it."""
    from support.workspace import build_workspace

    waited = time.monotonic()
    background = pytestconfig.stash.get(_COLCON_BUILD, None)
    if background is None:  # asked for by a test that does not name it (request.getfixturevalue)
        built = build_workspace(REPO_ROOT, tmp_path_factory.mktemp("colcon_ws"))
    else:
        built = background.result()
    print(
        f"\ncolcon build: {built['seconds']:.1f} s (in the background: {background is not None}); "
        f"the first test that needs it waited {time.monotonic() - waited:.1f} s for it"
    )
    return built


@pytest.fixture
def tmp_workspace(tmp_path: pathlib.Path) -> pathlib.Path:
    """A fresh colcon workspace directory with an empty src/ in it."""
    (tmp_path / "src").mkdir()
    return tmp_path


@pytest.fixture
def ros():
    """An rclpy context of its own with an executor spinning in a thread (ros_helpers.RosSession)."""
    from ros_helpers import RosSession  # here, not at the top: the model tests need no ROS

    session = RosSession()
    yield session
    session.close()


@pytest.fixture
def processes(tmp_path):
    """Node processes started by a test, all stopped (SIGINT, then SIGKILL) when it ends."""
    from ros_helpers import Processes

    group = Processes(tmp_path)
    yield group
    group.close()


@pytest.fixture(autouse=True)
def interpreter_settings_restored():
    """No test leaves an interpreter-wide setting changed for the tests after it (the realtime
    simulator sets the switch interval while its loop runs)."""
    import sys

    before = sys.getswitchinterval()
    yield
    assert sys.getswitchinterval() == before, "a test left sys.setswitchinterval changed"


# Tests that need what only some machines give (root and iproute2 for network namespaces) fail with
# the reason where it is missing: a machine that should run them (CI runs as root) then says so
# instead of passing without them. A caller who knows a machine lacks it excludes them by name, here
# and only here: STEWART_ROS_EXCLUDE=netns (README, "Set up and run").
EXCLUDABLE = {"netns": "the lossy-link tests: a veth pair between network namespaces, shaped by tc"}


def require(capability: str, missing: str | None) -> None:
    """Fail (or skip, when STEWART_ROS_EXCLUDE names ``capability``) with ``missing``, the reason."""
    assert capability in EXCLUDABLE, capability
    if missing is None:
        return
    excluded = os.environ.get("STEWART_ROS_EXCLUDE", "").replace(",", " ").split()
    if capability in excluded:
        pytest.skip(f"{EXCLUDABLE[capability]} excluded by STEWART_ROS_EXCLUDE: {missing}")
    pytest.fail(
        f"{EXCLUDABLE[capability]}: {missing}. Run as root with iproute2, or exclude them with "
        f"STEWART_ROS_EXCLUDE={capability}",
        pytrace=False,
    )


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "dds: starts rclpy or a process (DDS, node processes); applied by "
        "test/support/tiers.py, left out by make test-fast",
    )


def pytest_collection_modifyitems(config, items):
    """The dds marker on every test that starts rclpy or a process; in the fast tier (-m 'not dds')
    whatever slips through that reading fails when it starts one."""
    from support.tiers import guard_fast_tier, in_dds_tier

    for item in items:
        if in_dds_tier(item):
            item.add_marker(pytest.mark.dds)
    if " ".join(config.option.markexpr.split()) == "not dds":
        guard_fast_tier()


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """Which numba kernels this run compiled: after an edit of a kernel module the fast tier is slower
    by the compile, and says so."""
    import sys

    if "stewart_ros.model.jit" not in sys.modules:
        return
    report = sys.modules["stewart_ros.model.jit"].cache_report()
    if report.compiled:
        names = sorted(set(report.compiled))
        terminalreporter.write_line(
            f"numba compiled {len(report.compiled)} kernel signature(s) in this run: "
            f"{', '.join(names)} (why: {'; '.join(report.reasons)})"
        )
    else:
        terminalreporter.write_line(
            f"numba: {len(report.loaded)} kernel signature(s) loaded from the cache, none compiled"
        )
