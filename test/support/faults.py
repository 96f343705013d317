"""The realtime loop that the fault tests (test_ros_faults_*.py) disturb, its figures and the
observer that watches it."""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState

from ros_helpers import (
    NodeProcess,
    RosSession,
    TopicLog,
    pose_arrays,
    statuses,
)

SIM_STATUS = "simulator: state"
ID_STATUS = "inverse_dynamics: controller"
VIZ_STATUS = "rerun_viz: logging"
MS = 1_000_000  # ns
PUBLISH_RATE = 500.0  # Hz, the simulator's states and /clock
# Half speed: these tests are about what a fault does (stale commands, restarts, lost links), not about
# whether the machine holds a 1 kHz loop in real time (bench/bench_loop.py measures that). At full
# speed, on two cores shared with a browser or another test run, the timer-driven controller fell to
# 200 of its 500 commands a second and the loop, already behind, lost the platform; at half speed it
# has twice the wall time per step. Simulation-time figures (command_timeout, stamps) do not change.
REAL_TIME_FACTOR = 0.5
REALTIME = {"mode": "realtime", "publish_rate": PUBLISH_RATE, "real_time_factor": REAL_TIME_FACTOR}
CONTROLLER = {"use_sim_time": True, "trigger": "timer", "rate": PUBLISH_RATE}
COMMAND_TIMEOUT = 0.1  # s, the simulator's default
TRACKING = 0.5e-3  # m: "tracks" = this close to the held pose for TRACKED consecutive states
TRACKED = 250  # states, 0.5 s of simulation time at 500 Hz
# m: "holds the platform" under lost or dropped commands. Best-effort leg_forces are replaced by the
# next one 2 ms later and the simulator holds the last: at 20 % loss, a stale command (50 lost in a
# row) has odds of 0.2^50, and a held 2 ms-old command moves the platform by micrometres.
HELD = 1e-3
RECOVERY_TIMEOUT = 120.0  # s of wall time: a node process start (imports, numba cache) on a loaded machine


# -- helpers ---------------------------------------------------------------------------------------


class Observer:
    """The test's view of the loop: the simulator's state and every node's diagnostics."""

    def __init__(self, ros: RosSession, name: str = "fault_observer"):
        self.ros = ros
        self.node = ros.node(name)
        self.joints = TopicLog(self.node, JointState, "joint_states")
        self.poses = TopicLog(self.node, PoseStamped, "platform/pose")
        self.diagnostics = TopicLog(self.node, DiagnosticArray, "/diagnostics")

    def start(self) -> None:
        self.ros.add(self.node)

    def wait(self, predicate, timeout: float, what: str, alive: list[NodeProcess] = ()):
        """Poll predicate; fail at once (with the logs) when one of `alive` exits."""

        def check():
            for process in alive:
                if not process.running():
                    raise AssertionError(
                        f"{process.command[2] if len(process.command) > 2 else process.command} "
                        f"exited with {process.popen.returncode} while waiting for {what}:\n"
                        f"{process.describe()}"
                    )
            return predicate()

        try:
            return self.ros.wait_until(check, timeout, what)
        except AssertionError as error:
            if "timed out" in str(error):
                logs = "\n\n".join(p.describe() for p in alive)
                raise AssertionError(f"{error}\n{self.newest_statuses()}\n{logs}") from None
            raise

    def newest_statuses(self, back: int = 50) -> str:
        """The newest status of each node among the last `back` /diagnostics messages, with the wall
        time since it came: what each node said of itself when a wait timed out."""
        messages, arrivals = self.diagnostics.snapshot(0), list(self.diagnostics.arrivals)
        newest: dict = {}
        for index, array in enumerate(messages[-back:], start=max(len(messages) - back, 0)):
            for status in array.status:
                newest[(status.hardware_id, status.name)] = (index, status)
        now = time.monotonic()
        lines = []
        for (node, name), (index, status) in sorted(newest.items()):
            values = ", ".join(f"{kv.key}={kv.value}" for kv in status.values)
            age = now - arrivals[index] if index < len(arrivals) else float("nan")
            lines.append(f"  {node} [{name}], {age:.1f} s ago: {status.message!r}; {values}")
        return "newest statuses on /diagnostics:\n" + ("\n".join(lines) or "  none")

    def find(self, log: TopicLog, predicate, timeout: float, start: int, what: str, alive=()) -> tuple[int, object]:
        """(index, message) of the first message of `log` from index `start` on that satisfies
        predicate, as TopicLog.find; fails at once when one of `alive` exits, and with their logs on a
        timeout."""
        found: dict = {}

        def check():
            messages = log.snapshot(found.get("next", start))
            for offset, message in enumerate(messages):
                if predicate(message):
                    found["hit"] = (found.get("next", start) + offset, message)
                    return True
            found["next"] = found.get("next", start) + len(messages)
            return False

        self.wait(check, timeout, f"{what} on {log.topic}", alive)
        return found["hit"]

    def tracking_index(
        self, target, start: int, timeout: float, alive=(), tolerance: float = TRACKING, count: int = TRACKED
    ) -> int:
        """Index of the state that completes `count` consecutive states within `tolerance` of
        `target` (position, m), from index `start` on."""
        found = {}

        def predicate():
            messages = self.poses.snapshot()
            run = found.get("run", 0)
            for index in range(found.get("next", start), len(messages)):
                error = np.linalg.norm(pose_arrays(messages[index])[0] - target)
                run = run + 1 if error <= tolerance else 0
                if run >= count:
                    found["index"] = index
                    return True
            found["next"], found["run"] = len(messages), run
            return False

        self.wait(
            predicate,
            timeout,
            f"{count} consecutive states within {tolerance * 1e3:g} mm of "
            f"{np.round(np.asarray(target) * 1e3, 3).tolist()} mm",
            alive,
        )
        return found["index"]

    def status_values(self, name: str, start: int = 0) -> list:
        return statuses(self.diagnostics, name, start)


def wait_for_loop(observer: Observer, alive, target) -> int:
    """The realtime loop is up (the simulator has left its start-up hold) and the platform settled
    at `target`; the index of the state that completes the settling."""
    observer.wait(
        lambda: any(s.values.get("holding") == "False" for s in observer.status_values(SIM_STATUS)),
        RECOVERY_TIMEOUT,
        "the simulator released by a first command",
        alive,
    )
    return observer.tracking_index(target, 0, RECOVERY_TIMEOUT, alive)


def position_errors(messages, target) -> np.ndarray:
    return np.array([np.linalg.norm(pose_arrays(m)[0] - target) for m in messages])


def effort(message) -> tuple:
    return tuple(message.effort)


def log_text(process: NodeProcess) -> str:
    """The process's output so far (also after NodeProcess.stop, which closes the log)."""
    try:
        return process.log_path.read_text(errors="replace")
    except OSError:
        return ""


def assert_no_traceback(*processes: NodeProcess) -> None:
    for process in processes:
        assert "Traceback" not in log_text(process), f"{' '.join(process.command)}\n{log_text(process)[-4000:]}"
