"""The nodes together over real DDS, as a user runs them.

* The colcon-built executables, found the way `ros2 run` finds them, start and publish.
* A third-party controller written only from msg_docs/README.md (leg-space PD with gravity
  compensation on joint_states -> leg_forces) holds the platform against the lockstep simulator.
* The paper's Section IV example in lockstep (simulator + inverse_dynamics + trajectory_publisher
  processes) meets its target, bit-identically on two runs.
* A namespace, a remapped topic and a parameter file for both nodes: the loop still works.
* trajectory_publisher: --help, bad parameters, SIGINT/SIGTERM.
"""

from __future__ import annotations

import pathlib
import signal
import sys

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

from stewart_ros.model.platform import default_platform_path, paper_platform
from stewart_ros.model.rotations import rotation_angle_between
from stewart_ros.model.trajectories import PaperSectionIV
from stewart_ros.ros.conversions import quaternion_xyzw_to_matrix

import reference
from ros_helpers import (
    BIN,
    COMMANDS,
    LATCHED,
    NEGATIVE_MASS,
    PROMPT_EXIT_S,
    STARTUP_TIMEOUT,
    Processes,
    RosSession,
    TopicLog,
    assert_help_lists,
    assert_refused_at_start,
    pose_arrays,
    run_commands,
    stamp_ns,
    startup_runs,
    wait_for_graph,
    wait_for_status,
    warm_numba_cache,
)
from support.workspace import PACKAGE
from support.workspace import run as _run
from support.workspace import site_packages as _site_packages

MS = 1_000_000  # ns
NODES = ("simulator", "inverse_dynamics", "trajectory_publisher")
ID_STATUS = "inverse_dynamics: controller"


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels():
    warm_numba_cache()  # node processes then load the dynamics instead of compiling it in a callback


# -- the colcon-built executables -----------------------------------------------------------------


@pytest.fixture(scope="module")
def installed(colcon_workspace):
    """stewart_ros built with colcon (the run's workspace, conftest.colcon_workspace); the environment
    that `source install/setup.bash` would give (AMENT_PREFIX_PATH, PYTHONPATH)."""
    ws, prefix = colcon_workspace["ws"], colcon_workspace["prefix"]
    env = dict(colcon_workspace["env"])
    env.update(AMENT_PREFIX_PATH=str(prefix), PYTHONPATH=str(_site_packages(prefix)), PYTHONUNBUFFERED="1")
    return {"ws": ws, "prefix": prefix, "env": env}


def test_colcon_built_executables_start_and_publish(installed, ros, processes):
    ws, env = installed["ws"], installed["env"]
    # ros2 run: the package prefix from the ament index, then <prefix>/lib/<package>/<executable>.
    found = _run(
        [
            sys.executable,
            "-c",
            f"from ament_index_python.packages import get_package_prefix; print(get_package_prefix({PACKAGE!r}))",
        ],
        cwd=ws,
        env=env,
    ).stdout.strip()
    assert pathlib.Path(found) == installed["prefix"]
    imported = _run([sys.executable, "-c", "import stewart_ros; print(stewart_ros.__file__)"], cwd=ws, env=env)
    assert pathlib.Path(imported.stdout.strip()).is_relative_to(found), imported.stdout  # the installed copy

    executables = pathlib.Path(found) / "lib" / PACKAGE
    helps = run_commands({name: [executables / name, "--help"] for name in NODES}, env=env, cwd=ws)
    for name, (code, out, err, _) in helps.items():
        assert code == 0 and "parameters:" in out, (name, code, out, err)
        assert out.startswith(f"usage: ros2 run stewart_ros {name} [--help]"), out  # started as ros2 run starts it

    # The installed nodes publish. (Those that need no numba kernel to do so: the installed copy has
    # no compiled cache yet, and inverse_dynamics' first command compiles the dynamics, ~9 s here
    # against ~1 s warm. The lockstep simulator publishes and re-sends its initial state before
    # any physics step.)
    probe = ros.node("install_probe")
    poses = TopicLog(probe, PoseStamped, "platform/pose")
    joints = TopicLog(probe, JointState, "joint_states")
    trajectories = TopicLog(probe, MultiDOFJointTrajectory, "platform/trajectory", LATCHED)
    ros.add(probe)
    processes.start("simulator", {"mode": "lockstep"}, executable=executables / "simulator", env=env)
    processes.start(
        "trajectory_publisher", {"trajectory": "section3"}, executable=executables / "trajectory_publisher", env=env
    )
    try:
        pose = poses.wait_for(timeout=STARTUP_TIMEOUT, what="the installed simulator's state")
        joints.wait_for(timeout=STARTUP_TIMEOUT, what="the installed simulator's joint_states")
        trajectory = trajectories.wait_for(
            timeout=STARTUP_TIMEOUT, what="the installed trajectory_publisher's trajectory"
        )
    except AssertionError as error:
        raise AssertionError(f"{error}\n{processes.describe()}") from None
    assert stamp_ns(pose.header.stamp) == 0 and pose.header.frame_id == "base"
    np.testing.assert_allclose(pose_arrays(pose)[0], paper_platform().home_position, atol=1e-12)
    assert len(trajectory.points) == 1001 and list(trajectory.joint_names) == ["platform"]


# -- a third-party controller -----------------------------------------------------------------------


class LegSpacePD:
    """A controller written from msg_docs/README.md alone: it reads leg lengths and rates from
    joint_states and sends six leg forces (N, + = extension) on leg_forces, one per state in
    lockstep. tau = tau_static + Kp (l_cmd - l) - Kd ldot, tau_static the forces that hold the
    commanded pose at rest (gravity compensation)."""

    def __init__(self, ros: RosSession, platform_file, position, kp: float, kd: float):
        document = yaml.safe_load(pathlib.Path(platform_file).read_text())["platform"]
        base, top = np.array(document["base_points"]), np.array(document["platform_points"])
        position = np.asarray(position, dtype=float)
        self.lengths = np.linalg.norm(position + top - base, axis=1)  # the commanded pose, no rotation
        self.static = reference.holding_forces(position, np.eye(3), reference.Contract(platform_file))  # virtual work
        self.kp, self.kd = kp, kd
        self.node = ros.node("leg_space_pd")
        self.publisher = self.node.create_publisher(Float64MultiArray, "leg_forces", COMMANDS)
        self.node.create_subscription(JointState, "joint_states", self.on_state, COMMANDS)
        self.enabled = False
        self.answered = -1
        self.states = 0

    def on_state(self, message: JointState) -> None:
        stamp = stamp_ns(message.header.stamp)
        if not self.enabled or stamp == self.answered:  # the simulator re-sends a state it waits on
            return
        assert list(message.name) == [f"leg_{i}" for i in range(1, 7)]
        length, rate = np.array(message.position), np.array(message.velocity)
        forces = self.static + self.kp * (self.lengths - length) - self.kd * rate
        self.publisher.publish(Float64MultiArray(data=forces.tolist()))
        self.answered = stamp
        self.states += 1


def test_third_party_leg_space_pd_holds_a_commanded_pose(ros, processes):
    platform = paper_platform()
    command = platform.home_position + np.array([0.0, 0.0, 0.010])  # home + 10 mm in z
    controller = LegSpacePD(ros, default_platform_path(), command, kp=3000.0, kd=75.0)
    observer = ros.node("observer")
    poses = TopicLog(observer, PoseStamped, "platform/pose")
    ros.add(controller.node, observer)
    processes.start("simulator", {"mode": "lockstep", "control_period": 0.001})
    wait_for_graph(
        observer,
        lambda n: controller.publisher.get_subscription_count() >= 1 and n.count_publishers("joint_states") >= 1,
        "the simulator",
        processes,
    )
    poses.wait_for(timeout=STARTUP_TIMEOUT, what="the first state")
    controller.enabled = True  # answers from the next (re-sent) state on
    try:
        poses.wait_for(lambda m: stamp_ns(m.header.stamp) >= 1000 * MS, 120.0, what="1 s of simulation")
    except AssertionError as error:
        raise AssertionError(f"{error}\n{processes.describe()}") from None
    by_stamp = {stamp_ns(m.header.stamp): pose_arrays(m) for m in poses.snapshot()}
    stamps = np.array(sorted(by_stamp))
    error = np.array([np.linalg.norm(by_stamp[t][0] - command) for t in stamps])
    tilt = np.array([rotation_angle_between(np.eye(3), quaternion_xyzw_to_matrix(by_stamp[t][1])) for t in stamps])
    settled = stamps >= 500 * MS
    print(
        f"leg-space PD: error at 0.1 s {error[np.searchsorted(stamps, 100 * MS)] * 1e3:.3f} mm, max after 0.5 s "
        f"{error[settled].max() * 1e3:.3e} mm, at 1 s {error[-1] * 1e3:.3e} mm ({controller.states} commands)"
    )
    assert np.all(np.diff(stamps) == MS)  # one control period per command, none lost or doubled
    assert error[settled].max() < 1e-4, error[settled].max()  # within 0.1 mm
    assert np.degrees(tilt[settled].max()) < 0.01


class TimerDrivenPD:
    """A controller driven by a 1 kHz timer on simulation time (use_sim_time), as ros2_control's
    controller manager runs, written from msg_docs/README.md alone: each tick it answers with leg
    forces for the joint_states stamped with that tick's time, waiting for them when the tick comes
    first (topics are not ordered among each other), so that a lockstep run does not depend on which
    of /clock and the state arrives first."""

    def __init__(self, ros: RosSession, platform_file, position, kp: float, kd: float):
        from rclpy.node import Node
        from rclpy.parameter import Parameter

        contract = reference.Contract(platform_file)
        position = np.asarray(position, dtype=float)
        self.lengths = np.linalg.norm(position + contract.platform_points - contract.base_points, axis=1)
        self.static = reference.holding_forces(position, np.eye(3), contract)
        self.kp, self.kd = kp, kd
        self.node = Node("timer_pd", context=ros.context, parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.publisher = self.node.create_publisher(Float64MultiArray, "leg_forces", COMMANDS)
        self.node.create_subscription(JointState, "joint_states", self.on_state, COMMANDS)
        self.node.create_timer(0.001, self.on_tick)
        self.latest = None
        self.due = None
        self.ticks = self.commands = 0

    def on_state(self, message: JointState) -> None:
        self.latest = message
        self.answer()

    def on_tick(self) -> None:
        self.ticks += 1
        self.due = self.node.get_clock().now().nanoseconds
        self.answer()

    def answer(self) -> None:
        if self.due is None or self.latest is None or stamp_ns(self.latest.header.stamp) != self.due:
            return
        length, rate = np.array(self.latest.position), np.array(self.latest.velocity)
        forces = self.static + self.kp * (self.lengths - length) - self.kd * rate
        self.publisher.publish(Float64MultiArray(data=forces.tolist()))
        self.due = None
        self.commands += 1


def _timer_driven_run(log_dir: pathlib.Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    ros = RosSession()
    processes = Processes(log_dir)
    try:
        platform = paper_platform()
        observer = ros.node("observer")
        poses = TopicLog(observer, PoseStamped, "platform/pose")
        ros.add(observer)
        processes.start("simulator", {"mode": "lockstep"})
        # The simulator advances as soon as it sees the controller: the observer must hear it first
        # (a state of t = 0, re-sent while it waits), or the first periods may go by unrecorded.
        poses.wait_for(timeout=STARTUP_TIMEOUT, what="the state at t = 0")
        controller = TimerDrivenPD(
            ros, default_platform_path(), platform.home_position + [0.0, 0.0, 0.005], kp=3000.0, kd=75.0
        )
        ros.add(controller.node)
        try:
            poses.wait_for(lambda m: stamp_ns(m.header.stamp) >= 500 * MS, 180.0, what="0.5 s of simulation")
        except AssertionError as error:
            raise AssertionError(
                f"{error} ({controller.ticks} ticks, {controller.commands} commands)\n{processes.describe()}"
            ) from None
        recorded = {}
        for message in poses.snapshot():
            recorded.setdefault(stamp_ns(message.header.stamp), pose_arrays(message))
        return recorded
    finally:
        processes.close()
        ros.close()


def test_a_timer_driven_controller_on_simulation_time_runs_in_lockstep(tmp_path):
    """The simulator (lockstep) waits at t = 0 with the platform held until a controller that
    listens to /clock exists, then advances one period held, so that the controller's first tick
    comes; from then on each tick's command advances one period. Two runs are bit-identical."""
    runs = [_timer_driven_run(tmp_path / f"run{k}") for k in range(2)]
    stamps = sorted(t for t in runs[0] if t <= 500 * MS)
    assert stamps == [k * MS for k in range(501)], stamps[:5]  # every period once, none skipped
    target = paper_platform().home_position + [0.0, 0.0, 0.005]
    assert np.linalg.norm(runs[0][500 * MS][0] - target) < 1e-4  # it rose to the commanded pose
    for t in stamps:
        assert np.array_equal(runs[0][t][0], runs[1][t][0]) and np.array_equal(runs[0][t][1], runs[1][t][1]), t


# -- the paper's example, closed loop in lockstep ----------------------------------------------------


def _closed_loop_run(log_dir: pathlib.Path, in_process: bool = False) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Simulator (lockstep) + inverse_dynamics (computed torque, trigger state, wait_for_trajectory)
    + trajectory_publisher (section4) as processes, or (in_process) the simulator with the same
    controller inside it; the platform pose by stamp up to 1 s."""
    ros = RosSession()
    processes = Processes(log_dir)
    try:
        recorder = ros.node("recorder")
        poses = TopicLog(recorder, PoseStamped, "platform/pose")
        diagnostics = TopicLog(recorder, DiagnosticArray, "/diagnostics")
        ros.add(recorder)
        if in_process:
            processes.start(
                "simulator", {"mode": "lockstep", "controller": "computed_torque", "wait_for_trajectory": True}
            )
            wait_for_graph(recorder, lambda n: n.count_subscribers("platform/trajectory"), "the simulator", processes)
            poses.wait_for(timeout=STARTUP_TIMEOUT, what="the state at t = 0")
        else:
            processes.start("inverse_dynamics", {"trigger": "state", "wait_for_trajectory": True})
            processes.start("simulator", {"mode": "lockstep", "control_period": 0.001, "physics_step": 0.001})
            wait_for_graph(
                recorder,
                lambda n: (
                    n.count_publishers("leg_forces")
                    and n.count_subscribers("leg_forces")
                    and n.count_subscribers("platform/trajectory")
                ),
                "the simulator and the controller",
                processes,
            )
            poses.wait_for(timeout=STARTUP_TIMEOUT, what="the state at t = 0")  # recording before the motion starts
            # The controller has spun for a second (its first diagnostics): it has found the simulator,
            # so its first command is not lost (the simulator would wait forever for it).
            wait_for_status(diagnostics, ID_STATUS, lambda s: True, timeout=STARTUP_TIMEOUT)
        processes.start("trajectory_publisher", {"trajectory": "section4"})
        try:
            poses.wait_for(lambda m: stamp_ns(m.header.stamp) >= 1000 * MS, 180.0, what="the end of the motion")
        except AssertionError as error:
            raise AssertionError(f"{error}\n{processes.describe()}") from None
        recorded = {}
        for message in poses.snapshot():
            stamp = stamp_ns(message.header.stamp)
            if stamp <= 1000 * MS:
                recorded.setdefault(stamp, pose_arrays(message))  # a re-sent state once
        return recorded
    finally:
        processes.close()
        ros.close()


@pytest.fixture(scope="module")
def closed_loop_runs(tmp_path_factory):
    return [_closed_loop_run(tmp_path_factory.mktemp(f"closed_loop_{k}")) for k in range(2)]


def test_the_in_process_controller_and_the_python_api_give_the_two_node_result(closed_loop_runs, tmp_path):
    """The same loop three ways: two processes over DDS, the simulator with the controller inside,
    and stewart_ros.simulate on the trajectory_publisher's samples. Over DDS the pose travels as a
    quaternion, so the runs agree to rounding, not bit for bit."""
    import stewart_ros
    from stewart_ros.model.trajectories import SampledTrajectory

    two_nodes = closed_loop_runs[0]
    in_process = _closed_loop_run(tmp_path, in_process=True)
    stamps = sorted(two_nodes)
    assert stamps == list(np.arange(1001) * MS), "a state of the two-node run is missing"
    # The in-process run goes several times faster than real time: this process's monitor misses
    # states of it on a loaded machine (the publisher keeps the last 100; 949 of 1001 seen once).
    # Compared wherever both runs have a state: hundreds of them, from the start to the end.
    common = sorted(set(in_process) & set(stamps))
    assert len(common) >= 0.5 * len(stamps) and common[0] == 0, (len(common), len(in_process))
    times = np.arange(1001) * 1e-3
    samples = PaperSectionIV(paper_platform().home_position)(times)  # what trajectory_publisher sends
    run = stewart_ros.simulate(SampledTrajectory(times, *samples), platform=paper_platform())
    simulated = {t: (run.position[k], None) for k, t in enumerate(stamps)}
    for name, other, compared in (("in process", in_process, common), ("simulate", simulated, stamps)):
        difference = max(np.abs(two_nodes[t][0] - other[t][0]).max() for t in compared)
        print(f"two nodes against {name}: max position difference {difference:.2e} m")
        assert difference <= 1e-9, (name, difference)


def test_closed_loop_meets_the_paper_example_target(closed_loop_runs):
    recorded = closed_loop_runs[0]
    stamps = np.array(sorted(recorded))
    assert np.array_equal(stamps, np.arange(1001) * MS), "a state of the run is missing"
    desired = PaperSectionIV(paper_platform().home_position)(stamps * 1e-9)
    positions = np.array([recorded[t][0] for t in stamps])
    rotations = np.array([quaternion_xyzw_to_matrix(recorded[t][1]) for t in stamps])
    position_error = np.linalg.norm(positions - desired.position, axis=1).max()
    orientation_error = np.degrees(rotation_angle_between(desired.rotation, rotations).max())
    print(
        f"lockstep closed loop, section4: max position error {position_error * 1e3:.3e} mm, "
        f"max orientation error {orientation_error:.3e} deg"
    )
    assert position_error <= 0.01e-3, position_error
    assert orientation_error <= 0.005, orientation_error
    assert positions[-1][2] - positions[0][2] > 0.029  # it did rise 30 mm


def test_closed_loop_is_bit_identical_on_two_runs(closed_loop_runs):
    first, second = closed_loop_runs
    assert sorted(first) == sorted(second)
    stamps = sorted(first)
    assert np.array_equal(np.array([first[t][0] for t in stamps]), np.array([second[t][0] for t in stamps]))
    assert np.array_equal(np.array([first[t][1] for t in stamps]), np.array([second[t][1] for t in stamps]))


# -- a namespace, a remapping and a parameter file ---------------------------------------------------


def test_namespace_remapping_and_params_file(ros, processes, tmp_path):
    params = tmp_path / "stewart.yaml"
    params.write_text(
        yaml.safe_dump(
            {
                # Node name keys are fully qualified: the namespace is part of the name.
                "/stewart/simulator": {"ros__parameters": {"mode": "lockstep", "control_period": 0.002}},
                "/stewart/inverse_dynamics": {"ros__parameters": {"trigger": "state"}},
            }
        )
    )
    arguments = ["--params-file", params, "-r", "__ns:=/stewart", "-r", "leg_forces:=cmd"]
    probe = ros.node("graph_probe")
    poses = TopicLog(probe, PoseStamped, "/stewart/platform/pose")
    diagnostics = TopicLog(probe, DiagnosticArray, "/diagnostics")
    ros.add(probe)
    processes.start("simulator", ros_args=arguments)
    processes.start("inverse_dynamics", ros_args=arguments)
    wait_for_graph(
        probe,
        lambda n: n.count_publishers("/stewart/cmd") and n.count_subscribers("/stewart/cmd"),
        "/stewart/cmd",
        processes,
    )
    try:
        # The loop works under the namespace: 2 ms per command (from the file), holding home.
        last = poses.wait_for(lambda m: stamp_ns(m.header.stamp) >= 200 * MS, 60.0, what="the loop running")
    except AssertionError as error:
        raise AssertionError(f"{error}\n{processes.describe()}") from None
    stamps = sorted({stamp_ns(m.header.stamp) for m in poses.snapshot()})
    assert all(t % (2 * MS) == 0 for t in stamps), stamps[:10]
    np.testing.assert_allclose(pose_arrays(last)[0], paper_platform().home_position, atol=1e-6)

    topics = dict(probe.get_topic_names_and_types())
    for name in (
        "/stewart/joint_states",
        "/stewart/platform/pose",
        "/stewart/platform/twist",
        "/stewart/cmd",
        "/stewart/platform/trajectory",
        "/clock",
        "/diagnostics",
    ):
        assert name in topics, sorted(topics)
    for name in ("/stewart/leg_forces", "/leg_forces", "/joint_states", "/stewart/clock", "/stewart/diagnostics"):
        assert probe.count_publishers(name) == 0 and probe.count_subscribers(name) == 0, name
    services = dict(probe.get_service_names_and_types())
    assert "/stewart/simulator/reset" in services, sorted(services)
    status = wait_for_status(diagnostics, "simulator: state", lambda s: s.values.get("mode") == "lockstep")
    hardware = [s.hardware_id for a in diagnostics.snapshot() for s in a.status if s.name == "simulator: state"]
    assert hardware[0] == "/stewart/simulator", hardware[:1]
    assert status.values["commands_rejected"] == "0"


# -- trajectory_publisher: command line and signals ----------------------------------------------------

TRAJECTORY_PARAMETERS = (
    "trajectory",
    "file",
    "sample_period",
    "start_delay",
    "stamp_zero",
    "target_position",
    "target_orientation",
    "duration",
    "exit_after_publish",
)
BAD_PARAMETERS = {
    "trajectory:=bogus": "trajectory",
    "trajectory:=file": "file",  # without a file
    NEGATIVE_MASS: "platform_mass",
}


@pytest.fixture(scope="module")
def quick_runs(tmp_path_factory):
    """--help and every bad parameter, run all at once (each is a ~1 s process start)."""
    return startup_runs("trajectory_publisher", BAD_PARAMETERS, tmp_path_factory.mktemp("platform"))


def test_trajectory_publisher_help_lists_the_parameters(quick_runs):
    assert_help_lists(quick_runs["--help"], "trajectory_publisher", TRAJECTORY_PARAMETERS)


@pytest.mark.parametrize("argument", BAD_PARAMETERS)
def test_trajectory_publisher_bad_parameter_exits_2_naming_it(quick_runs, argument):
    assert_refused_at_start(quick_runs[argument], BAD_PARAMETERS[argument])


def test_trajectory_publisher_sigint_and_sigterm_exit_0_promptly(ros, processes):
    probe = ros.node("signal_probe")
    ros.add(probe)
    tags = {"sigint": signal.SIGINT, "sigterm": signal.SIGTERM}
    started = {
        tag: processes.start(
            "trajectory_publisher", {}, ["-r", f"__ns:=/{tag}"], executable=BIN / "trajectory_publisher", tag=tag
        )
        for tag in tags
    }
    for tag in tags:
        wait_for_graph(
            probe,
            lambda n, t=tag: n.count_publishers(f"/{t}/platform/trajectory") >= 1,
            f"trajectory_publisher /{tag}",
            processes,
        )
    results = {tag: started[tag].signal_and_wait(sig) for tag, sig in tags.items()}
    print(f"trajectory_publisher shutdown: {results}")
    for tag, (code, seconds) in results.items():
        assert code == 0, f"{tag}: exit {code}\n{started[tag].describe()}"
        assert seconds <= PROMPT_EXIT_S, f"{tag}: {seconds:.2f} s"
        assert "Traceback" not in started[tag].output(), started[tag].describe()
