"""Golden traces: the behaviour of a known commit, frozen as data, for a refactor to reproduce bit for bit.

Each trace is a set of named float arrays in ``test/data/golden/<name>.npz`` (compressed), with the
commit and the machine that recorded it. Two kinds:

* offline cases (``OFFLINE``): ``stewart_ros.simulate`` on the paper's motions (Section III's sinusoid,
  Section IV, a quintic move; feed-forward and the other integrators), the simulation core with every
  plant model on (a payload grasped mid-run, an external wrench in either frame and its timeout, joint
  friction, actuator delay, lag and rate limit, sensor noise), the end stops, and the model's public
  functions (inverse and forward dynamics with and without a wrench, the dynamics terms, the
  integrators);
* lockstep over ROS (``LOCKSTEP``): the simulator node in lockstep with the inverse-dynamics node as
  processes (with and without the plant models), and with its in-process controller
  (``controller:=computed_torque``), driven by the trajectory_publisher's Section IV. Recorded is what a
  subscriber (or a bag) sees: the bytes of ``platform/pose``, ``platform/twist``, ``joint_states`` and
  ``leg_forces`` (and ``platform/desired_pose`` in process), decoded to their float fields.

Regenerate with ``tools/record_golden.py`` (only on purpose: a trace is the reference, not a
snapshot of whatever the code does today). The tests that compare against them are
test/test_golden.py (offline) and test/test_ros_golden.py (lockstep).

numba compiles for the host CPU and numpy picks SIMD loops by the CPU's features, so the last bits
can differ from one kind of machine to another: the trace records the machine (``machine``) and a
mismatch says which it was recorded on.
"""

from __future__ import annotations

import dataclasses
import platform as host
import subprocess
from pathlib import Path
from typing import Callable

import numpy as np

GOLDEN_DIR = Path(__file__).resolve().parent.parent / "data" / "golden"
MS = 1_000_000  # ns


# -- storing and comparing ------------------------------------------------------------------------


def machine() -> str:
    """The CPU model and this Python's numpy and numba versions: what the last bits depend on."""
    import numba

    model = host.machine()  # not host.processor(): it runs `uname -p`, a process (the fast tier has none)
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}; numpy {np.__version__}; numba {numba.__version__}"


def _commit() -> str:
    try:
        root = Path(__file__).resolve().parent.parent.parent
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        return head.stdout.strip() + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def path_of(name: str) -> Path:
    return GOLDEN_DIR / f"{name}.npz"


def save(name: str, arrays: dict[str, np.ndarray]) -> Path:
    """Write one trace (float64 and int64 arrays by name) with the commit and machine that made it."""
    GOLDEN_DIR.mkdir(parents=True, exist_ok=True)
    path = path_of(name)
    meta = {"_commit": np.array(_commit()), "_machine": np.array(machine())}
    np.savez_compressed(path, **arrays, **meta)
    return path


def load(name: str) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """(arrays, {"commit": ..., "machine": ...}) of a stored trace."""
    with np.load(path_of(name)) as data:
        arrays = {k: data[k] for k in data.files if not k.startswith("_")}
        meta = {k[1:]: str(data[k]) for k in data.files if k.startswith("_")}
    return arrays, meta


def differences(expected: dict[str, np.ndarray], actual: dict[str, np.ndarray]) -> list[str]:
    """What differs, bit for bit (np.array_equal; NaN equal to NaN), one line per array: shape or dtype,
    or the count of differing elements and the largest difference."""
    lines = []
    for key in sorted(set(expected) | set(actual)):
        if key not in actual or key not in expected:
            lines.append(f"{key}: {'missing' if key not in actual else 'not in the golden trace'}")
            continue
        e, a = np.asarray(expected[key]), np.asarray(actual[key])
        if e.shape != a.shape or e.dtype != a.dtype:
            lines.append(f"{key}: shape/dtype {a.shape} {a.dtype}, golden {e.shape} {e.dtype}")
        elif not np.array_equal(e, a, equal_nan=e.dtype.kind == "f"):
            differ = ~((e == a) | (np.isnan(e) & np.isnan(a))) if e.dtype.kind == "f" else e != a
            worst = np.max(np.abs(e[differ].astype(float) - a[differ].astype(float)))
            lines.append(f"{key}: {int(np.count_nonzero(differ))} of {e.size} elements differ, by up to {worst:.3e}")
    return lines


# On another kind of machine than the one that recorded a trace the last bits may differ (see the
# module's notes): there the trace is held to this relative tolerance instead, which still fails on
# any change of the physics, and the bit-for-bit check waits for a trace recorded on that machine.
# The paper's platform is open-loop unstable (e-fold in 0.114 s): over the traces' few seconds a
# last-bit difference grows by up to ~1e4.
OTHER_MACHINE_RTOL = 1e-9


def _close(expected: np.ndarray, actual: np.ndarray) -> bool:
    """Within OTHER_MACHINE_RTOL, relative to the larger of 1 and the trace's largest magnitude."""
    scale = max(1.0, float(np.nanmax(np.abs(expected), initial=0.0)))
    return bool(np.allclose(actual, expected, rtol=OTHER_MACHINE_RTOL, atol=OTHER_MACHINE_RTOL * scale, equal_nan=True))


def rows_equal(meta: dict) -> Callable[[np.ndarray, np.ndarray], bool]:
    """How a received row is matched against a golden one (golden first): bit for bit on the kind of
    machine that recorded the trace, to OTHER_MACHINE_RTOL on another."""
    if meta.get("machine") == machine():
        return lambda golden_row, row: np.array_equal(golden_row, row)
    return lambda golden_row, row: golden_row.shape == row.shape and _close(golden_row, row)


def unexplained_differences(name: str, expected: dict, actual: dict, meta: dict) -> list[str]:
    """differences(expected, actual), less those that another kind of machine than the recorder's
    explains (float arrays within OTHER_MACHINE_RTOL: said on stdout); empty when the trace holds."""
    lines = differences(expected, actual)
    here = machine()
    if not lines or meta.get("machine") == here:
        return lines
    close = {
        k
        for k in expected
        if k in actual
        and expected[k].shape == actual[k].shape
        and expected[k].dtype.kind == "f"
        and _close(expected[k], actual[k])
    }
    lines = [line for line in lines if line.split(":", 1)[0] not in close]
    if lines:
        return lines + [f"recorded on {meta.get('machine')}, run on {here}"]
    print(
        f"golden trace {name}: recorded on {meta.get('machine')}, run on {here}: within "
        f"{OTHER_MACHINE_RTOL:g} relative, not bit for bit (record it here: tools/record_golden.py)"
    )
    return []


def assert_matches(name: str, actual: dict[str, np.ndarray]) -> None:
    """The trace equals the stored one, bit for bit (to OTHER_MACHINE_RTOL on another kind of
    machine than the one that recorded it); else AssertionError listing what differs."""
    expected, meta = load(name)
    lines = unexplained_differences(name, expected, actual, meta)
    if lines:
        raise AssertionError(
            f"golden trace {name} (commit {meta.get('commit')}) not reproduced:\n  " + "\n  ".join(lines)
        )


# -- offline cases ------------------------------------------------------------------------------


def _platform():
    from stewart_ros.model.platform import paper_platform

    return paper_platform()


def _loaded_platform(platform=None, mass: float = 0.4, com=(0.01, -0.02, 0.03)):
    from stewart_ros.model.platform import payload_fields

    platform = platform or _platform()
    inertia = np.array([[2e-3, 1e-4, -2e-4], [1e-4, 3e-3, 5e-5], [-2e-4, 5e-5, 4e-3]])
    return dataclasses.replace(platform, **payload_fields(mass, com, inertia))


def _run_arrays(run) -> dict[str, np.ndarray]:
    """The arrays of a stewart_ros.simulate Run (the desired motion packed, 24 per row)."""
    arrays = {
        name: np.asarray(getattr(run, name), dtype=float)
        for name in (
            "times",
            "position",
            "rotation",
            "velocity",
            "angular_velocity",
            "acceleration",
            "angular_acceleration",
            "forces",
            "applied",
            "leg_lengths",
        )
    }
    if run.desired is not None:
        arrays["desired"] = np.concatenate([np.reshape(x, (len(run.times), -1)) for x in run.desired], axis=1)
    arrays["fault"] = np.array(run.fault is not None)
    return arrays


def simulate_section3() -> dict[str, np.ndarray]:
    """Section III's sinusoid (eq. 23) under computed torque, 1 s."""
    import stewart_ros
    from stewart_ros.model.trajectories import PaperSinusoid

    platform = _platform()
    return _run_arrays(stewart_ros.simulate(PaperSinusoid(platform.home_position), platform=platform))


def simulate_section4() -> dict[str, np.ndarray]:
    """Section IV (eqs. 27-28) under computed torque, 1 s."""
    import stewart_ros
    from stewart_ros.model.trajectories import PaperSectionIV

    platform = _platform()
    return _run_arrays(stewart_ros.simulate(PaperSectionIV(platform.home_position), platform=platform))


def simulate_section4_feedforward_semi_implicit() -> dict[str, np.ndarray]:
    """Section IV, the paper's pure feed-forward (kp = kd = 0), semi-implicit Euler, 2 ms control period."""
    import stewart_ros
    from stewart_ros.model.trajectories import PaperSectionIV

    platform = _platform()
    return _run_arrays(
        stewart_ros.simulate(
            PaperSectionIV(platform.home_position),
            platform=platform,
            kp=0.0,
            kd=0.0,
            integrator="semi-implicit",
            control_period=2e-3,
        )
    )


def simulate_section4_paper_euler() -> dict[str, np.ndarray]:
    """Section IV under computed torque, the paper's Euler scheme (eqs. 25-26), 0.3 s."""
    import stewart_ros
    from stewart_ros.model.trajectories import PaperSectionIV

    platform = _platform()
    return _run_arrays(
        stewart_ros.simulate(
            PaperSectionIV(platform.home_position), platform=platform, duration=0.3, integrator="paper-euler"
        )
    )


def simulate_quintic() -> dict[str, np.ndarray]:
    """A quintic rest-to-rest move off home, turning 6 degrees about a skew axis, 0.6 s, with a
    0.5 ms physics step under a 1 ms control period."""
    import stewart_ros
    from stewart_ros.model.rotations import exp_so3
    from stewart_ros.model.trajectories import QuinticMove

    platform = _platform()
    home = platform.home_position
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    move = QuinticMove(home, np.eye(3), home + [0.01, -0.008, 0.02], exp_so3(np.radians(6.0) * axis), duration=0.5)
    return _run_arrays(stewart_ros.simulate(move, platform=platform, duration=0.6, physics_step=5e-4))


def simulate_own_law_at_the_stops() -> dict[str, np.ndarray]:
    """A control law of the user's that pushes every leg out with 200 N, then pulls two: the legs reach
    their upper stroke limits (the end stops), 0.15 s, forces clamped to max_force."""
    import stewart_ros

    platform = _platform()

    def law(t, state):
        forces = np.full(6, 200.0)
        if t > 0.1:
            forces[[1, 4]] = -1e4  # beyond max_force: clamped
        return forces

    return _run_arrays(stewart_ros.simulate(controller=law, platform=platform, duration=0.15))


def plant_models() -> dict[str, np.ndarray]:
    """The simulation core with every plant model on, under the computed-torque controller (the loop
    of stewart_ros.simulate, stepped here because simulate takes no plant models): Section IV with a
    payload, joint friction (viscous and Coulomb), actuators with delay, lag and rate limit, sensor
    noise, an external wrench in the base frame (known to the controller, feed-forward) then one in
    the platform frame that times out, and the payload swapped for another mid-run; 0.6 s."""
    from stewart_ros.model.state import PlatformState
    from stewart_ros.model.trajectories import PaperSectionIV, SampledTrajectory
    from stewart_ros.sim.actuators import ActuatorConfig
    from stewart_ros.sim.closed_loop import ClosedLoop
    from stewart_ros.sim.controller import Controller, ControllerConfig
    from stewart_ros.sim.sensors import SensorConfig
    from stewart_ros.sim.simulation import Simulation, SimulationConfig

    platform = _loaded_platform()
    motion = PaperSectionIV(platform.home_position)
    config = SimulationConfig(
        commands_expire=False,
        wrench_timeout=0.05,
        viscous_friction=20.0,
        coulomb_friction=0.3,
        coulomb_velocity=2e-3,
        actuators=ActuatorConfig(delay=2e-3, time_constant=4e-3, rate_limit=2e3),
        sensors=SensorConfig(
            seed=7,
            length_noise=1e-6,
            length_quantum=1e-6,
            rate_noise=1e-5,
            position_noise=2e-6,
            orientation_noise=1e-5,
            velocity_noise=1e-5,
            angular_velocity_noise=1e-4,
        ),
    )
    simulation = Simulation(platform, config, PlatformState.at_rest(platform.home_position))
    controller = Controller(platform, ControllerConfig(kp=900.0, kd=60.0), platform.home_position)
    times = np.linspace(0.0, 1.0, 1001)
    controller.set_trajectory(SampledTrajectory(times, *motion(times)), 0)
    loop = ClosedLoop(simulation, controller, MS)
    base_wrench = np.array([0.5, -0.3, -1.2, 0.02, 0.01, -0.015])
    body_wrench = np.array([-0.2, 0.4, 0.3, -0.01, 0.02, 0.005])
    count = 601
    rows: dict[str, list] = {
        k: []
        for k in (
            "state",
            "measured",
            "lengths",
            "rates",
            "measured_lengths",
            "measured_rates",
            "forces",
            "command",
            "applied",
            "desired",
            "wrench",
        )
    }
    for k in range(count):
        if k == 50:
            simulation.set_wrench(base_wrench, "base")
            controller.set_wrench(base_wrench)
        if k == 300:
            heavier = _loaded_platform(mass=0.9, com=(-0.015, 0.01, 0.04))
            simulation.set_platform(heavier)
            controller.set_platform(heavier)
        if k == 400:
            simulation.set_wrench(body_wrench, "platform")
            controller.set_wrench(np.zeros(6))
        rows["state"].append(simulation.packed_state.copy())
        rows["measured"].append(np.array(simulation.measured_state))
        rows["lengths"].append(simulation.leg_lengths.copy())
        rows["rates"].append(simulation.leg_rates.copy())
        rows["measured_lengths"].append(np.array(simulation.measured_leg_lengths))
        rows["measured_rates"].append(np.array(simulation.measured_leg_rates))
        loop.command()
        rows["forces"].append(loop.forces.copy())
        rows["command"].append(simulation.command.copy())
        rows["desired"].append(controller.desired.copy())
        simulation.advance(loop.control_ns)
        rows["applied"].append(np.array(simulation.applied))
        rows["wrench"].append(simulation.wrench.copy())
    arrays = {k: np.array(v, dtype=float) for k, v in rows.items()}
    arrays["counts"] = np.array([simulation.counts[k] for k in sorted(simulation.counts)], dtype=np.int64)
    arrays["fault"] = np.array(simulation.fault is not None)
    return arrays


def model_functions() -> dict[str, np.ndarray]:
    """The model's public functions on 101 samples of Section IV, with a payload: inverse dynamics
    (batched and one state, with and without a wrench), forward acceleration, the dynamics terms,
    kinetic and potential energy, computed torque, and the three integrators."""
    from stewart_ros.model.control import computed_torque
    from stewart_ros.model.dynamics import (
        dynamics_terms,
        forward_acceleration,
        inverse_dynamics,
        kinetic_energy,
        potential_energy,
    )
    from stewart_ros.model.integrators import integrate, interpolated_forces, rk4_step, semi_implicit_euler_step
    from stewart_ros.model.state import PlatformState
    from stewart_ros.model.trajectories import PaperSectionIV, TrajectorySample

    platform = _loaded_platform()
    motion = PaperSectionIV(platform.home_position)
    times = np.linspace(0.0, 1.0, 101)
    sample = motion(times)
    state = (sample.position, sample.rotation, sample.velocity, sample.angular_velocity)
    wrench = np.array([0.7, -0.4, -2.0, 0.03, -0.02, 0.01])
    arrays = {}
    arrays["inverse"] = inverse_dynamics(platform, *sample)
    arrays["inverse_wrench"] = inverse_dynamics(platform, *sample, wrench=wrench)
    arrays["inverse_one"] = np.array([inverse_dynamics(platform, *(x[k] for x in sample)) for k in range(0, 101, 10)])
    arrays["inverse_one_wrench"] = np.array(
        [inverse_dynamics(platform, *(x[k] for x in sample), wrench=wrench) for k in range(0, 101, 10)]
    )
    tau = arrays["inverse"] + np.linspace(-0.5, 0.5, 6)
    arrays["forward"] = np.concatenate(forward_acceleration(platform, *state, tau), axis=-1)
    arrays["forward_wrench"] = np.concatenate(forward_acceleration(platform, *state, tau, wrench=wrench), axis=-1)
    arrays["forward_one_wrench"] = np.concatenate(
        forward_acceleration(platform, *(x[50] for x in state), tau[50], wrench=wrench)
    )
    terms = dynamics_terms(platform, *state)
    for name in terms._fields:
        arrays[f"terms_{name}"] = getattr(terms, name)
    arrays["kinetic_energy"] = kinetic_energy(platform, *state)
    arrays["potential_energy"] = potential_energy(platform, sample.position, sample.rotation)
    arrays["computed_torque"] = np.array(
        [
            computed_torque(
                platform,
                TrajectorySample(*(x[k] for x in sample)),
                PlatformState(*(x[k] + 1e-4 * (j % 3) for j, x in enumerate(state))),
                2500.0,
                100.0,
            )
            for k in range(0, 101, 10)
        ]
    )
    arrays["feedforward"] = np.array(
        [
            computed_torque(platform, TrajectorySample(*(x[k] for x in sample)), None, 0.0, 0.0)
            for k in range(0, 101, 10)
        ]
    )
    forces = interpolated_forces(times, arrays["inverse"])
    start = PlatformState(*(x[0] for x in state))
    for method in ("rk4", "semi-implicit", "paper-euler"):
        solution = integrate(platform, start, forces, times[:31], dt=1e-3, method=method)
        arrays[f"integrate_{method}"] = np.concatenate(
            [
                solution.position,
                solution.rotation.reshape(-1, 9),
                solution.velocity,
                solution.angular_velocity,
                solution.acceleration,
                solution.angular_acceleration,
            ],
            axis=1,
        )
    middle = PlatformState(*(x[40] for x in state))
    arrays["rk4_step"] = rk4_step(platform, middle, 0.4, 1e-3, forces).packed()
    arrays["semi_implicit_step"] = semi_implicit_euler_step(platform, middle, 0.4, 1e-3, forces).packed()
    return arrays


OFFLINE: dict[str, Callable[[], dict[str, np.ndarray]]] = {
    "simulate_section3": simulate_section3,
    "simulate_section4": simulate_section4,
    "simulate_section4_feedforward_semi_implicit": simulate_section4_feedforward_semi_implicit,
    "simulate_section4_paper_euler": simulate_section4_paper_euler,
    "simulate_quintic": simulate_quintic,
    "simulate_own_law_at_the_stops": simulate_own_law_at_the_stops,
    "plant_models": plant_models,
    "model_functions": model_functions,
}


# -- lockstep over ROS ------------------------------------------------------------------------------

# The simulator's parameters of the loaded lockstep run, and the controller's: a payload, friction,
# actuator lag, sensor noise; the controller knows the wrench that is published before the motion.
LOADED_WRENCH = (0.4, -0.3, -1.0, 0.02, -0.01, 0.015)
LOADED_SIMULATOR = {
    "payload": [0.4, 0.01, -0.02, 0.03],
    "joint_viscous_friction": 20.0,
    "joint_coulomb_friction": 0.3,
    "joint_coulomb_velocity": 2e-3,
    "actuator_time_constant": 4e-3,
    "actuator_delay": 2e-3,
    "sensor_seed": 3,
    "sensor_position_noise": 2e-6,
    "sensor_orientation_noise": 1e-5,
    "sensor_velocity_noise": 1e-5,
    "sensor_angular_velocity_noise": 1e-4,
    "sensor_length_noise": 1e-6,
    "sensor_rate_noise": 1e-5,
}
LOADED_CONTROLLER = {
    "payload": [0.4, 0.01, -0.02, 0.03],
    "feedforward_wrench": list(LOADED_WRENCH),
    "kp": 900.0,
    "kd": 60.0,
}

# name: (in process, simulator parameters, controller parameters, wrench published before the motion)
LOCKSTEP: dict[str, tuple[bool, dict, dict, tuple | None]] = {
    "lockstep_external": (False, {}, {}, None),
    "lockstep_in_process": (True, {}, {}, None),
    "lockstep_external_loaded": (False, LOADED_SIMULATOR, LOADED_CONTROLLER, LOADED_WRENCH),
}
END_NS = 1000 * MS  # the Section IV motion's end: the states up to it are recorded


@dataclasses.dataclass
class LockstepRecording:
    """What the recorder received, decoded: by stamp (ns) for the stamped topics, in order for leg_forces."""

    states: dict[int, np.ndarray]  # stamp -> pose (7: position, quaternion x y z w), twist (6), joints (18)
    forces: list[np.ndarray]  # leg_forces in the order received
    desired: dict[int, np.ndarray]  # stamp -> desired pose (7), in process only
    resent_differ: list[int]  # stamps whose re-sent state was not the first one's bytes


STATE_COLUMNS = 31  # of LockstepRecording.states' rows


def _decode(data: bytes, msg_type):
    """A message of its serialized bytes, by rclpy (the reader of any ROS 2 subscriber)."""
    from rclpy.serialization import deserialize_message

    return deserialize_message(data, msg_type)


def _stamp(message) -> int:
    return int(message.header.stamp.sec) * 1_000_000_000 + int(message.header.stamp.nanosec)


def _pose_row(message) -> np.ndarray:
    p, q = message.pose.position, message.pose.orientation
    return np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w], dtype=float)


def _twist_row(message) -> np.ndarray:
    v, w = message.twist.linear, message.twist.angular
    return np.array([v.x, v.y, v.z, w.x, w.y, w.z], dtype=float)


def _joints_row(message) -> np.ndarray:
    return np.concatenate([message.position, message.velocity, message.effort]).astype(float)


FORCES = 1000  # leg_forces kept: the answers to the states at 0, 1, ..., 999 ms


def recording_arrays(recording: LockstepRecording) -> dict[str, np.ndarray]:
    """The trace of a recording: stamps and state rows in stamp order, the first FORCES leg_forces in
    order, and (in process) the desired poses by stamp."""
    stamps = np.array(sorted(recording.states), dtype=np.int64)
    arrays = {
        "stamps": stamps,
        "states": np.array([recording.states[t] for t in stamps], dtype=float).reshape(-1, STATE_COLUMNS),
        "forces": np.array(recording.forces[:FORCES], dtype=float).reshape(-1, 6),
    }
    if recording.desired:
        desired_stamps = np.array(sorted(recording.desired), dtype=np.int64)
        arrays["desired_stamps"] = desired_stamps
        arrays["desired"] = np.array([recording.desired[t] for t in desired_stamps], dtype=float)
    return arrays


def run_lockstep(name: str, log_dir: Path, *, timeout: float = 240.0) -> LockstepRecording:
    """One lockstep run of LOCKSTEP[name] (node processes, real DDS): the simulator waits for the
    trajectory, the controller (a process, or in the simulator) answers each state, the
    trajectory_publisher sends Section IV; everything received up to END_NS. Needs the ROS test
    environment (conftest's ROS_DOMAIN_ID etc.) and ros_helpers."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ros_helpers import (
        DEEP,
        STARTUP_TIMEOUT,
        Processes,
        RosSession,
        TopicLog,
        wait_for_graph,
        wait_for_status,
        wait_until,
    )

    in_process, simulator_parameters, controller_parameters, wrench = LOCKSTEP[name]
    ros = RosSession()
    processes = Processes(log_dir)
    received: dict[str, list[bytes]] = {"pose": [], "twist": [], "joints": [], "forces": [], "desired": []}

    def keep(key):
        return lambda data: received[key].append(bytes(data))  # raw: nothing decoded on the way

    try:
        recorder = ros.node("golden_recorder")
        types = {
            "pose": PoseStamped,
            "twist": TwistStamped,
            "joints": JointState,
            "forces": Float64MultiArray,
            "desired": PoseStamped,
        }
        topics = {
            "pose": "platform/pose",
            "twist": "platform/twist",
            "joints": "joint_states",
            "forces": "leg_forces",
            "desired": "platform/desired_pose",
        }
        for key, topic in topics.items():
            if key != "desired" or in_process:
                recorder.create_subscription(types[key], topic, keep(key), DEEP, raw=True)
        diagnostics = TopicLog(recorder, DiagnosticArray, "/diagnostics")
        wrench_publisher = recorder.create_publisher(WrenchStamped, "platform/wrench", 10)
        ros.add(recorder)
        if in_process:
            processes.start(
                "simulator",
                {
                    "mode": "lockstep",
                    "controller": "computed_torque",
                    "wait_for_trajectory": True,
                    **simulator_parameters,
                    **controller_parameters,
                },
            )
            wait_for_graph(
                recorder,
                lambda n: n.count_subscribers("platform/trajectory") and n.count_publishers("leg_forces"),
                "the simulator",
                processes,
            )
        else:
            processes.start(
                "inverse_dynamics", {"trigger": "state", "wait_for_trajectory": True, **controller_parameters}
            )
            processes.start(
                "simulator",
                {"mode": "lockstep", "control_period": 0.001, "physics_step": 0.001, **simulator_parameters},
            )
            wait_for_graph(
                recorder,
                lambda n: (
                    n.count_publishers("leg_forces") >= 1
                    and n.count_subscribers("leg_forces") >= 2
                    and n.count_subscribers("platform/trajectory")
                ),
                "the simulator and the controller",
                processes,
            )
        ros.wait_until(
            lambda: received["pose"] and received["joints"] and received["twist"], STARTUP_TIMEOUT, "the state at t = 0"
        )
        if not in_process:
            # The controller has spun for a second (its first diagnostics): it has found the simulator, so
            # its first command is not lost (the simulator would wait forever for it).
            wait_for_status(diagnostics, "inverse_dynamics: controller", lambda s: True, timeout=STARTUP_TIMEOUT)
        if wrench is not None:
            message = WrenchStamped()
            message.header.frame_id = "base"
            f, n = message.wrench.force, message.wrench.torque
            f.x, f.y, f.z, n.x, n.y, n.z = wrench
            # Taken before the motion starts (the simulator counts it), so that it acts from the first step.
            wrench_publisher.publish(message)
            wait_for_status(
                diagnostics,
                "simulator: state",
                lambda s: s.values.get("wrenches_received") == "1",
                timeout=STARTUP_TIMEOUT,
                what="the wrench taken",
            )
        processes.start("trajectory_publisher", {"trajectory": "section4"})
        stamped = ("pose", "twist", "joints", "desired") if in_process else ("pose", "twist", "joints")

        def ended() -> bool:
            # Each topic on its own: the recorder's executor may be behind on one and ahead on another.
            return all(received[key] and _stamp(_decode(received[key][-1], types[key])) >= END_NS for key in stamped)

        try:
            wait_until(ended, timeout, "the end of the motion on every state topic", interval=0.05)
            ros.check()
        except AssertionError as error:
            raise AssertionError(f"{error}\n{processes.describe()}") from None
    finally:
        processes.close()
        ros.close()
    return _decoded(received)


def _decoded(received: dict[str, list[bytes]]) -> LockstepRecording:
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    resent_differ: set[int] = set()

    def by_stamp(messages, msg_type, row):
        first: dict[int, bytes] = {}
        for data in messages:
            stamp = _stamp(_decode(data, msg_type))
            if stamp > END_NS:
                continue
            if stamp in first:
                if first[stamp] != data:
                    resent_differ.add(stamp)
            else:
                first[stamp] = data
        return {stamp: row(_decode(data, msg_type)) for stamp, data in first.items()}

    poses = by_stamp(received["pose"], PoseStamped, _pose_row)
    twists = by_stamp(received["twist"], TwistStamped, _twist_row)
    joints = by_stamp(received["joints"], JointState, _joints_row)
    states = {
        t: np.concatenate([poses[t], twists[t], joints[t]]) for t in sorted(set(poses) & set(twists) & set(joints))
    }
    desired = by_stamp(received["desired"], PoseStamped, _pose_row)
    forces = [np.array(_decode(data, Float64MultiArray).data, dtype=float) for data in received["forces"]]
    return LockstepRecording(states, forces, desired, sorted(resent_differ))


def matched_in_order(
    received: list[np.ndarray], golden: np.ndarray, equal: Callable[[np.ndarray, np.ndarray], bool] = np.array_equal
) -> tuple[int, int]:
    """(rows matched, index in ``golden`` of the last one matched, -1 for none): the received rows
    taken in order, each found (``equal``: bit for bit by default, see rows_equal) in what follows the
    last match in ``golden`` (a row lost on the way is a gap), up to the first row found nowhere there
    (a difference, or a row past the golden trace's end)."""
    matched, position = 0, 0
    last = -1
    for row in received:
        while position < len(golden) and not equal(golden[position], row):
            position += 1
        if position == len(golden):
            break
        matched, last, position = matched + 1, position, position + 1
    return matched, last
