"""Each node's interface written once, as data with no ROS: its parameters (a table of Param rows:
type by default, range, choices, read-only or live, description with units) and its topics (by name,
from stewart_ros.contract), in one NodeInterface per node (SIMULATOR, INVERSE_DYNAMICS,
TRAJECTORY_PUBLISHER, RERUN_VIZ at the end of this module).

Everything else is made from these: the descriptors the nodes declare (stewart_ros.ros.parameters),
the typed, frozen parameters object each node reads (NodeInterface.Parameters, as
generate_parameter_library gives a C++ controller its struct), ``--help``, config/<node>.yaml and the
parameter tables of msg_docs/README.md (``python -m stewart_ros.contract_docs --write``). The sweeps
(stewart_ros.sweep) read the simulator's table, which holds its in-process controller's, by name.

The simulator's table: PLATFORM_PARAMETERS (its platform), PLANT_PARAMETERS (the plant beyond the
paper's ideal mechanism: actuators, joint friction, sensors), CONTROLLER_PARAMETERS (the
computed-torque controller's, which the inverse-dynamics node declares too) and its own.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from stewart_ros import contract
from stewart_ros.model.trajectories import BUILT_IN
from stewart_ros.sim.actuators import ActuatorConfig
from stewart_ros.sim.controller import ControllerConfig
from stewart_ros.sim.driver import Pacing
from stewart_ros.sim.sensors import SensorConfig
from stewart_ros.sim.simulation import INTEGRATORS, SimulationConfig


class ConfigError(ValueError):
    """A parameter or parameter file that makes the node unable to start; the message names it."""


@dataclass(frozen=True)
class Param:
    """One parameter of a node: its name, default (whose type is the parameter's), description (with
    its units: the descriptor's, --help's and the parameter file's comment), what check_parameter
    enforces, and whether it may change while the node runs (``live``; else read-only)."""

    name: str
    default: Any
    description: str
    choices: tuple = ()
    minimum: float | None = None  # exclusive lower bound for numbers
    at_least: float | None = None  # inclusive lower bound for numbers
    maximum: float | None = None  # inclusive upper bound for numbers
    length: int | None = None  # required length of an array (empty allowed when default is empty)
    array_type: type = float  # element type of an array: what an empty default is declared as
    live: bool = False  # may change at run time (ros2 param set); else read-only, set at start-up only
    doc: str = ""  # msg_docs' meaning (markdown), where it says more than the description
    default_doc: str = ""  # msg_docs' word on what the default means ("the platform's home position")

    def __post_init__(self):
        # check_parameter reads every array as numbers: double arrays only, until a table needs more.
        if isinstance(self.default, list) and (
            self.array_type is not float or not all(isinstance(v, float) for v in self.default)
        ):
            raise TypeError(f"parameter {self.name}: only double arrays are supported")


def constraints(p: Param) -> str:
    """What check_parameter enforces beyond the type, in words (a descriptor's additional_constraints)."""
    parts = [f"one of: {', '.join(p.choices)}"] if p.choices else []
    parts += [
        f"{sign} {bound:g}"
        for sign, bound in ((">", p.minimum), (">=", p.at_least), ("<=", p.maximum))
        if bound is not None
    ]
    if p.length is not None:
        parts.append(f"{p.length} numbers" + (", or empty" if p.default == [] else ""))
    return "; ".join(parts)


def check_parameter(p: Param, value):
    """The value, converted and checked against the table entry; ConfigError names what is wrong."""
    if isinstance(p.default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"parameter {p.name}: expected true or false, got {value!r}")
        return value
    if isinstance(p.default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise ConfigError(f"parameter {p.name}: expected a finite number, got {value!r}")
        _check_bounds(p, value)
        return float(value)
    if isinstance(p.default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"parameter {p.name}: expected an integer, got {value!r}")
        _check_bounds(p, value)
        return value
    if isinstance(p.default, str):
        if not isinstance(value, str):
            raise ConfigError(f"parameter {p.name}: expected a string, got {value!r}")
        if p.choices and value not in p.choices:
            raise ConfigError(f"parameter {p.name}: expected one of {', '.join(p.choices)}, got {value!r}")
        return value
    # Arrays: of doubles (see Param), given as numbers.
    if value is not None and (isinstance(value, (str, bytes)) or not hasattr(value, "__len__")):
        raise ConfigError(f"parameter {p.name}: expected a list of numbers, got {value!r}")
    try:
        array = np.asarray(list(value) if value is not None else [], dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"parameter {p.name}: expected a list of numbers, got {value!r}") from None
    if array.size and (p.length is not None and array.size != p.length):
        raise ConfigError(f"parameter {p.name}: expected {p.length} numbers, got {list(value)!r}")
    if not np.all(np.isfinite(array)):
        raise ConfigError(f"parameter {p.name}: every value must be finite, got {list(value)!r}")
    return array


def _check_bounds(p: Param, value) -> None:
    if p.minimum is not None and not value > p.minimum:
        raise ConfigError(f"parameter {p.name}: must be greater than {p.minimum}, got {value!r}")
    if p.at_least is not None and not value >= p.at_least:
        raise ConfigError(f"parameter {p.name}: must be at least {p.at_least}, got {value!r}")
    if p.maximum is not None and not value <= p.maximum:
        raise ConfigError(f"parameter {p.name}: must be at most {p.maximum}, got {value!r}")


# The platform of a node: its file, and a payload that replaces the file's (a load grasped or let go).
PLATFORM_PARAMETERS = [
    Param(
        "platform_file",
        "",
        "platform YAML file; empty = the installed config/paper_platform.yaml",
        doc="platform description (YAML, SI)",
        default_doc="the installed `config/paper_platform.yaml`",
    ),
    Param(
        "payload",
        [],
        "payload fixed to the platform: [mass kg, cx, cy, cz m in the platform frame], optionally "
        "followed by [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] kg*m^2 about its centre of mass; empty = the platform file's; "
        "[0, 0, 0, 0] = none (docs/payload.md)",
        live=True,
        doc=(
            "a payload fixed to the platform, replacing the file's: `[mass, cx, cy, cz]` (kg; its centre of mass "
            "in m, in `platform`) for a point mass, or those and `[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]` (kg·m², about "
            "its centre of mass, in `platform`'s axes); `[0, 0, 0, 0]` = none. The pose published stays that of "
            "`platform`. Changeable at run time (a load grasped or let go); the nodes log each change. Give the "
            "simulator and `inverse_dynamics` the same: the inverse dynamics assume it. See `docs/payload.md`."
        ),
        default_doc="the platform file's",
    ),
]


PLANT_PARAMETERS = [
    Param(
        "actuator_delay",
        0.0,
        "s, transport delay of the leg force commands (whole physics steps)",
        at_least=0.0,
        doc="s, transport delay of the commands on their way to the actuators (in whole physics steps)",
    ),
    Param(
        "actuator_time_constant",
        0.0,
        "s, first-order response of each leg's force to its command; 0 = at once",
        at_least=0.0,
        doc="s, first-order response of each leg's force to its command, T f' = c - f; 0 = at once",
    ),
    Param(
        "actuator_rate_limit",
        0.0,
        "N/s, fastest change of a leg's force; 0 = none",
        at_least=0.0,
        doc="N/s, the fastest a leg's force changes; 0 = no limit",
    ),
    Param(
        "actuator_min_force",
        [],
        "N per leg, the least force each actuator exerts; empty = no limit",
        length=6,
        doc=(
            "N per leg, the range of force each actuator exerts (a weaker pull than push, say); beyond "
            "`max_force` a command is still clamped or refused first"
        ),
        default_doc="no limit",
    ),
    Param(
        "actuator_max_force",
        [],
        "N per leg, the greatest force each actuator exerts; empty = no limit",
        length=6,
        doc=(
            "N per leg, the range of force each actuator exerts (a weaker pull than push, say); beyond "
            "`max_force` a command is still clamped or refused first"
        ),
        default_doc="no limit",
    ),
    Param(
        "joint_viscous_friction",
        0.0,
        "N*s/m, viscous friction b l' in each leg's prismatic joint",
        at_least=0.0,
        doc="N·s/m, friction b l' in each leg's prismatic joint, against its rate",
    ),
    Param(
        "joint_coulomb_friction",
        0.0,
        "N, Coulomb friction F_c tanh(l' / joint_coulomb_velocity) in each leg's prismatic joint",
        at_least=0.0,
        doc=(
            "N, Coulomb friction F_c tanh(l' / `joint_coulomb_velocity`) in each prismatic joint (a smooth law: "
            "no sticking)"
        ),
    ),
    Param(
        "joint_coulomb_velocity",
        1e-3,
        "m/s, the leg rate over which the Coulomb friction builds up",
        minimum=0.0,
        doc="m/s, the leg rate over which that friction builds up",
    ),
    Param(
        "sensor_seed",
        0,
        "seed of the sensors' noise: a lockstep run with one seed is the same run again",
        at_least=0,
        doc="seed of the sensors' noise (Gaussian): a lockstep run with one seed is the same run again",
    ),
    Param(
        "sensor_length_noise",
        0.0,
        "m, standard deviation of the measured leg lengths",
        at_least=0.0,
        doc="m, standard deviation of the measured leg lengths (`joint_states`)",
    ),
    Param(
        "sensor_length_bias",
        [],
        "m per leg, added to the measured leg lengths; empty = none",
        length=6,
        doc="m per leg, added to the measured lengths",
        default_doc="none",
    ),
    Param(
        "sensor_length_quantum",
        0.0,
        "m, resolution of the measured leg lengths; 0 = none",
        at_least=0.0,
        doc="m, resolution of the measured lengths (rounded to a multiple); 0 = none",
    ),
    Param(
        "sensor_rate_noise",
        0.0,
        "m/s, standard deviation of the measured leg rates",
        at_least=0.0,
        doc="m/s, standard deviation of the measured leg rates (`joint_states`)",
    ),
    Param(
        "sensor_position_noise",
        0.0,
        "m, standard deviation per axis of the measured position",
        at_least=0.0,
        doc=(
            "m and rad, standard deviations per axis of the measured pose (`platform/odom`, `platform/pose`); "
            "the orientation's error is a small rotation in `base`"
        ),
    ),
    Param(
        "sensor_orientation_noise",
        0.0,
        "rad, standard deviation per axis of the measured orientation's error",
        at_least=0.0,
        doc=(
            "m and rad, standard deviations per axis of the measured pose (`platform/odom`, `platform/pose`); "
            "the orientation's error is a small rotation in `base`"
        ),
    ),
    Param(
        "sensor_velocity_noise",
        0.0,
        "m/s, standard deviation per axis of the measured velocity",
        at_least=0.0,
        doc="m/s and rad/s, likewise for the twist",
    ),
    Param(
        "sensor_angular_velocity_noise",
        0.0,
        "rad/s, standard deviation per axis of the measured angular velocity",
        at_least=0.0,
        doc="m/s and rad/s, likewise for the twist",
    ),
    Param(
        "sensor_delay",
        0.0,
        "s, age of the measured state when it is published (whole physics steps)",
        at_least=0.0,
        doc="s, age of the measurement when it is published (in whole physics steps)",
    ),
]


def _floats(values) -> tuple[float, ...]:
    """Plain floats of a parameter's array (messages then show numbers, not numpy reprs)."""
    return tuple(float(v) for v in values)


def plant_config(p: Any) -> dict:
    """The SimulationConfig fields of the PLANT_PARAMETERS of a parameters object (ValueError for
    values the cores refuse)."""
    actuators = ActuatorConfig(
        delay=p.actuator_delay,
        time_constant=p.actuator_time_constant,
        rate_limit=p.actuator_rate_limit,
        min_force=_floats(p.actuator_min_force),
        max_force=_floats(p.actuator_max_force),
    )
    sensors = SensorConfig(
        seed=p.sensor_seed,
        length_noise=p.sensor_length_noise,
        length_bias=_floats(p.sensor_length_bias),
        length_quantum=p.sensor_length_quantum,
        rate_noise=p.sensor_rate_noise,
        position_noise=p.sensor_position_noise,
        orientation_noise=p.sensor_orientation_noise,
        velocity_noise=p.sensor_velocity_noise,
        angular_velocity_noise=p.sensor_angular_velocity_noise,
        delay=p.sensor_delay,
    )
    return dict(
        actuators=actuators,
        sensors=sensors,
        viscous_friction=p.joint_viscous_friction,
        coulomb_friction=p.joint_coulomb_friction,
        coulomb_velocity=p.joint_coulomb_velocity,
    )


def simulation_config(p: Any) -> SimulationConfig:
    """The Simulation's config of the simulator's parameters (ValueError for values it refuses)."""
    return SimulationConfig(
        physics_step=p.physics_step,
        integrator=p.integrator,
        command_timeout=p.command_timeout,
        timeout_policy=p.timeout_policy,
        commands_expire=p.mode == "realtime",
        force_limit_policy=p.force_limit_policy,
        hold_until_first_command=p.hold_until_first_command,
        wrench_timeout=p.wrench_timeout,
        **plant_config(p),
    )


def pacing(p: Any) -> Pacing:
    """The simulator's pacing parameters, which its driver reads every step."""
    return Pacing(real_time_factor=p.real_time_factor, publish_rate=p.publish_rate)


def controller_config(p: Any) -> ControllerConfig:
    """The ControllerConfig of the CONTROLLER_PARAMETERS of a parameters object; ConfigError for
    values the controller refuses."""
    try:
        return ControllerConfig(
            kp=p.kp,
            kd=p.kd,
            state_timeout=p.state_timeout,
            max_jacobian_condition=p.max_jacobian_condition,
            setpoint_window=p.setpoint_window,
            max_state_speed=p.max_state_speed,
            max_state_angular_speed=p.max_state_angular_speed,
        )
    except ValueError as error:
        raise ConfigError(f"parameters {error}") from None


CONTROLLER_PARAMETERS = [
    Param(
        "kp",
        2500.0,
        "1/s^2, proportional gain of the computed-torque law (0 with kd 0: feed-forward only)",
        at_least=0.0,
        live=True,
        doc="1/s², proportional gain (ω_n = 50 rad/s)",
    ),
    Param(
        "kd",
        100.0,
        "1/s, derivative gain",
        at_least=0.0,
        live=True,
        doc="1/s, derivative gain (critical damping 2 ω_n)",
    ),
    Param(
        "hold_position",
        [],
        "m, pose held before the first trajectory; empty = home",
        length=3,
        doc="m, the pose held before the first trajectory",
        default_doc="home",
    ),
    Param(
        "hold_orientation", [0.0, 0.0, 0.0, 1.0], "quaternion x, y, z, w of the held pose", length=4, doc="x, y, z, w"
    ),
    Param(
        "setpoint_window",
        5,
        "pose_setpoint samples fitted to estimate velocity and acceleration",
        minimum=0,
        doc=(
            "number of recent `pose_setpoint` samples fitted, by least squares with a quadratic, to estimate "
            "velocity and acceleration"
        ),
    ),
    Param(
        "state_timeout",
        0.1,
        "s: an older measured state is not used (feed-forward fallback)",
        minimum=0.0,
        live=True,
        doc=(
            "s. With feedback on, the node falls back to feed-forward when the measured state is older than this "
            "(and reports it)."
        ),
    ),
    Param(
        "wait_for_trajectory",
        False,
        "lockstep: no step (no command) until a trajectory or setpoint has arrived, "
        "so that a lockstep simulation starts with the motion, deterministically",
        doc=(
            "`trigger: state` only: answer no state until a trajectory or setpoint has been accepted. A lockstep "
            "simulation then waits at t = 0 and starts with the motion, deterministically (the demo and the "
            "tests use this)."
        ),
    ),
    Param(
        "max_jacobian_condition",
        500.0,
        "trajectories through poses with cond(J) above this are rejected "
        "(the paper's motions: 35-39; singular at a 90 deg turn about z)",
        minimum=1.0,
        live=True,
        doc=(
            "a trajectory or setpoint through a pose whose cond(J) is above this is rejected by the controller "
            "(`inverse_dynamics`, or the simulator with `controller: computed_torque`; a trajectory is "
            "checked at its points and, where they are sparser than 1 ms, along its interpolated path every 1 ms "
            "of trajectory time, at most 20 000 poses). The paper's motions have 35-39; the platform is singular "
            "at a 90° turn about z. The simulator also reports a cond(J) above this in `/diagnostics` as near a "
            "singularity (WARN), while it lasts."
        ),
    ),
    Param(
        "max_state_speed",
        100.0,
        "m/s: a measured state moving faster is refused as a broken measurement "
        "(no platform of this kind moves so; under max_force for its whole stroke it reaches a few m/s)",
        minimum=0.0,
        live=True,
        doc=(
            "m/s. A measured twist faster than this is refused (counted in `states_rejected`) as a broken "
            "measurement: no platform of this kind moves so (under `max_force` over its whole stroke the paper's "
            "platform reaches a few m/s)"
        ),
    ),
    Param(
        "max_state_angular_speed",
        1000.0,
        "rad/s: a measured state turning faster is refused",
        minimum=0.0,
        live=True,
        doc="rad/s, likewise for the angular velocity",
    ),
    Param(
        "feedforward_wrench",
        [],
        "known external wrench on the platform, [fx, fy, fz (N), nx, ny, nz (N*m)] at "
        "the platform frame's origin in the base frame, left to itself by the forces; empty = none",
        length=6,
        live=True,
        doc=(
            "a known external wrench, `[fx, fy, fz, nx, ny, nz]` (N, N·m) at the platform frame's origin in "
            "`base`, that the forces leave to it: tau = J^-T (M x'' + C x' + G - w)"
        ),
        default_doc="none",
    ),
]

SIMULATOR_PARAMETERS = [
    *PLATFORM_PARAMETERS,
    Param(
        "initial_position",
        [],
        "m, platform origin in the base frame; empty = the platform's home",
        length=3,
        doc="m, in `base`",
        default_doc="the platform's home position",
    ),
    Param(
        "initial_orientation",
        [0.0, 0.0, 0.0, 1.0],
        "quaternion x, y, z, w",
        length=4,
        doc="quaternion x, y, z, w (ROS order)",
    ),
    Param(
        "mode",
        "realtime",
        "realtime: paced by the wall clock; lockstep: one control_period per leg_forces message "
        "(or, with controller computed_torque, as fast as it goes)",
        choices=("realtime", "lockstep"),
        doc=(
            "`realtime`: physics paced by the wall clock. `lockstep`: publish the state, wait for the next "
            "`leg_forces`, then advance one `control_period`; with `controller: computed_torque`, step as fast "
            "as it goes, every state published, deterministically."
        ),
    ),
    Param(
        "controller",
        "external",
        "external: leg_forces from another node; computed_torque: the inverse-dynamics "
        "controller in this process (its parameters below), taking platform/trajectory and platform/pose_setpoint",
        choices=("external", "computed_torque"),
        doc=(
            "`external`: the forces come on `leg_forces` from another node (the two-node system, your "
            "controller). `computed_torque`: the simulator runs the inverse-dynamics node's controller itself, "
            "by a function call every `control_period` (as gz_ros2_control runs controllers inside Gazebo): it "
            "subscribes `platform/trajectory` and `platform/pose_setpoint`, takes the inverse-dynamics "
            "parameters below (`kp` ... `feedforward_wrench`), and publishes `leg_forces` (what it applied), "
            "`platform/desired_pose` and `platform/desired_twist` besides the state, so observers, bags and "
            "`rerun_viz` see the same topics as with two nodes."
        ),
    ),
    Param("physics_step", 0.001, "s, fixed integration step", minimum=0.0, doc="s, the integrator's fixed step"),
    Param(
        "integrator", "rk4", "integration scheme", choices=INTEGRATORS, doc="`rk4`, `semi-implicit` or `paper-euler`"
    ),
    Param(
        "control_period",
        0.001,
        "s, simulated time advanced per command (lockstep; the in-process controller's period)",
        minimum=0.0,
        doc=(
            "s. In lockstep, the simulated time advanced per command; a whole number of physics steps, the last "
            "one shortened if needed. With `controller: computed_torque`, the controller's period (also in "
            "realtime)."
        ),
    ),
    Param(
        "publish_rate",
        1000.0,
        "Hz, state publishing in realtime mode",
        minimum=0.0,
        live=True,
        doc="Hz, state publishing in realtime mode. In lockstep, every state is published.",
    ),
    Param(
        "real_time_factor",
        1.0,
        "simulated seconds per wall-clock second (realtime mode)",
        minimum=0.0,
        live=True,
        doc="realtime mode: simulated seconds per wall-clock second",
    ),
    Param(
        "command_timeout",
        0.1,
        "s of simulated time after which a command is stale (realtime mode)",
        minimum=0.0,
        live=True,
        doc=(
            "s of simulated time. An older command is stale. In lockstep, a missing command does not make "
            "anything stale: the simulator just waits."
        ),
    ),
    Param(
        "wrench_timeout",
        0.0,
        "s of simulated time a platform/wrench is applied; 0 = until the next one",
        at_least=0.0,
        live=True,
        doc="s of simulation time a `platform/wrench` is applied; 0 = until the next one",
    ),
    Param(
        "timeout_policy",
        "zero",
        "forces when the command is stale",
        choices=("zero", "hold"),
        live=True,
        doc=(
            "`zero`: stale means zero forces. `hold`: keep the last forces. A warning and a diagnostics entry "
            "are issued either way."
        ),
    ),
    Param(
        "force_limit_policy",
        "clamp",
        "a force beyond the platform's max_force",
        choices=("clamp", "reject"),
        live=True,
        doc="a command beyond the platform's `max_force`: `clamp` it (and report) or `reject` the whole message",
    ),
    Param(
        "hold_until_first_command",
        True,
        "keep the platform locked at its initial pose until the first valid "
        "command (realtime: simulated time runs; lockstep: it advances one held period at a time for a controller "
        "on simulation time)",
        doc=(
            "the platform stays locked at its initial pose until the first valid command. In realtime, simulated "
            "time (and `/clock`) runs meanwhile, so sim-time controllers can start; in lockstep time stands, "
            'except for one held period at a time for a controller on simulation time (see "Writing your own '
            'controller").'
        ),
    ),
    *PLANT_PARAMETERS,
    Param("publish_clock", True, "publish /clock with the simulation time", doc="publish `/clock` (simulation time)"),
    Param(
        "lockstep_resend_period",
        0.2,
        "s of wall time: lockstep re-sends the state while no command arrives",
        minimum=0.0,
        doc=(
            "s of wall time. In lockstep, the state is re-sent at this period while no command has arrived yet "
            "(start-up handshake). A re-sent state keeps its stamp, and the inverse-dynamics node answers each "
            "stamp only once."
        ),
    ),
    *CONTROLLER_PARAMETERS,
    Param(
        "base_frame",
        "base",
        "frame id of the base",
        doc="frame id of the base: of the state, the motions and the wrenches it takes; motions in another frame are refused",
    ),
    Param(
        "platform_frame",
        "platform",
        "frame id of the platform",
        doc="frame id of the platform (`platform/odom`'s `child_frame_id`); a `platform/wrench` may be given in it",
    ),
    Param(
        "viewer_rate",
        20.0,
        "Hz of wall time: platform/markers and description/joint_states for RViz and "
        "Foxglove, while subscribed; 0 = off",
        at_least=0.0,
        doc=(
            "Hz of wall time: `platform/markers` and `description/joint_states`, each only while somebody "
            "subscribes; `0` = off"
        ),
    ),
    Param(
        "viewer_stream_rate",
        100.0,
        "Hz of simulation time: the viewer/ topics (the state, the commands applied "
        "and, with controller computed_torque, the desired motion, for rerun_viz), while subscribed; 0 = off",
        at_least=0.0,
        doc=(
            "Hz of simulation time: the viewers' stream `viewer/platform/pose`, `viewer/platform/twist`, "
            "`viewer/joint_states`, `viewer/leg_force_commands` (and, with `controller: computed_torque`, "
            "`viewer/platform/desired_pose`, `viewer/platform/desired_twist`), each only while somebody "
            "subscribes; `0` = none of these topics"
        ),
    ),
]


INVERSE_DYNAMICS_PARAMETERS = [
    *PLATFORM_PARAMETERS,
    Param(
        "trigger",
        "state",
        "state: one command per new state stamp, at the state's own time (realtime and "
        "lockstep, no use_sim_time needed); timer: publish at rate on the node clock (use_sim_time against a "
        "simulator)",
        choices=("state", "timer"),
        doc=(
            "`state`: publish once per new state stamp, as lockstep needs, and in realtime at the simulator's "
            "`publish_rate`; the node's time is the newest state stamp (simulation time, also without "
            "`use_sim_time`). `timer`: publish at `rate` on the node clock; against a simulator this needs "
            "`use_sim_time: true`, or the node's clock and the state stamps disagree (see `state_timeout`)."
        ),
    ),
    Param(
        "state_topic",
        "odom",
        "odom: the measured state from platform/odom (one message a state); pose_twist: "
        "from platform/pose and platform/twist (paired by stamp)",
        choices=("odom", "pose_twist"),
        doc=(
            "where the measured state comes from: `odom` (`platform/odom`, one message a state) or `pose_twist` "
            "(`platform/pose` and `platform/twist`, paired by stamp)"
        ),
    ),
    Param(
        "rate",
        1000.0,
        "Hz, command rate for trigger timer (node clock, sim time aware)",
        minimum=0.0,
        doc="Hz, for `trigger: timer`",
    ),
    *CONTROLLER_PARAMETERS,
    Param(
        "base_frame",
        "base",
        "frame id of the published desired pose and twist, and of the motion it takes",
        doc="frame id of the published desired pose and twist, and of the trajectories and setpoints it takes",
    ),
    Param(
        "viewer_stream_rate",
        100.0,
        "Hz of simulation time: viewer/platform/desired_pose and desired_twist (the "
        "desired motion for rerun_viz), while subscribed; 0 = off",
        at_least=0.0,
        doc=(
            "Hz of simulation time: `viewer/platform/desired_pose` and `viewer/platform/desired_twist` (the "
            "viewers' stream of the desired motion), each only while somebody subscribes; `0` = none of these "
            "topics"
        ),
    ),
]


TRAJECTORY_PUBLISHER_PARAMETERS = [
    Param(
        "trajectory",
        "section4",
        "which motion",
        choices=(*BUILT_IN, "file"),
        doc=(
            "`section3` (paper eq. 23 sinusoid), `section4` (eqs. 27-28), `quintic` (move to "
            "`target_position`/`target_orientation` in `duration`), `file` (a YAML or CSV file)"
        ),
    ),
    Param(
        "file",
        "",
        "for trajectory file: a CSV (the stewart-ros CSV contract) or YAML list of points",
        doc=(
            "for `trajectory: file`. A CSV in the CSV contract (`t,x,y,z,qw,qx,qy,qz,vx,...,alz`), or a YAML "
            "list of `{t, position: [x,y,z], orientation: [x,y,z,w], velocity?: [6], acceleration?: [6]}`."
        ),
    ),
    Param(
        "platform_file",
        "",
        "platform YAML (its home pose starts the analytic motions); empty = the paper's",
        doc="as for the simulator: its home pose starts the analytic motions and is `target_position`'s default",
        default_doc="the installed paper platform",
    ),
    Param(
        "sample_period",
        0.001,
        "s between trajectory points of the analytic motions",
        minimum=0.0,
        doc="s between the trajectory's points (analytic trajectories)",
    ),
    Param("duration", 1.0, "s, for quintic", minimum=0.0, doc="s, for `quintic`"),
    Param(
        "target_position",
        [],
        "m, end of the quintic move; empty = home",
        length=3,
        doc="m, for `quintic`",
        default_doc="home",
    ),
    Param(
        "target_orientation",
        [0.0, 0.0, 0.0, 1.0],
        "quaternion x, y, z, w at the end of the quintic move",
        length=4,
        doc="for `quintic`",
    ),
    Param(
        "stamp_zero",
        True,
        "zero header stamp (start on receipt); false: stamp = now + start_delay",
        doc="publish a zero stamp (start on receipt)",
    ),
    Param(
        "start_delay",
        0.0,
        "s after now when stamp_zero is false",
        at_least=0.0,
        doc=(
            "s. The trajectory's `header.stamp` is the node clock's now + delay; 0 with `stamp_zero: true` means "
            '"start on receipt". With `use_sim_time` the node waits for the first `/clock` before it stamps and '
            "publishes (before it, now is 0, which would start the motion in the simulation's past)."
        ),
    ),
    Param("base_frame", "base", "frame id", doc="frame id of the trajectory's header"),
    Param(
        "exit_after_publish",
        False,
        "exit once a subscriber has had the trajectory for 2 s",
        doc="exit 2 s after publishing, once subscribers have had time to take it",
    ),
]


FLUSH_AGE_S = 0.1  # s of wall time a logged row waits for its batch at most: a live viewer updates at ~10 Hz
# To a file, rows wait longer: each send is a chunk per entity (18), and every chunk costs the file
# its header and an entry of the index (footer) written at the end, ~2 KB in memory when that is made
# (stewart_ros.viz.recording.add_footer): every 0.1 s, a 10-minute run's file held 108,000 chunks.
SAVE_FLUSH_AGE_S = 10.0

RERUN_VIZ_PARAMETERS = [
    Param(
        "output",
        "save",
        "spawn: a native viewer (needs a display); save: an .rrd file; connect: a running viewer "
        "at url; serve: a web viewer on 127.0.0.1 (web_port)",
        choices=("spawn", "save", "connect", "serve"),
        doc=(
            "`save`: write `rrd_path`. `spawn`: a native viewer (needs a display). `connect`: a running viewer "
            "at `url`. `serve`: a web viewer bound to 127.0.0.1 on `web_port`."
        ),
    ),
    Param("rrd_path", "stewart_ros.rrd", "file for output save", doc="file for `output: save`"),
    Param(
        "url",
        "rerun+http://127.0.0.1:9876/proxy",
        "viewer for output connect; for spawn, its port is the new viewer's",
        doc="viewer for `output: connect`",
    ),
    Param(
        "web_port",
        9090,
        "port of the web viewer for output serve (127.0.0.1)",
        minimum=0,
        maximum=65535,
        doc="port of the web viewer for `output: serve`",
    ),
    Param(
        "platform_file",
        "",
        "platform YAML (hinge points, limits); empty = the installed paper platform",
        doc="as for the simulator (hinge points, limits)",
    ),
    Param(
        "source",
        "auto",
        "viewer: the viewers' stream (viewer/ topics, at the publishers' viewer_stream_rate); "
        "full: the 1 kHz topics (platform/pose, joint_states, leg_forces, ...: a played-back bag, another "
        "simulator); auto: the stream when it has a publisher, else the 1 kHz topics",
        choices=("auto", "viewer", "full"),
        doc=(
            "`viewer`: the viewers' stream (`viewer/...`); `full`: the 1 kHz topics; `auto`: the stream where "
            "there is one, else the 1 kHz topics (see above)"
        ),
    ),
    Param(
        "max_rate",
        100.0,
        "Hz of simulation time: states logged at most this often, the first of each 1/max_rate (0 < rate)",
        minimum=0.0,
        live=True,
        doc="Hz of simulation time: states are logged at most this often, the first of each 1/`max_rate`",
    ),
    # A rr.log per entity and state costs 0.1-0.5 ms of CPU (~1 s per simulated second at 100 Hz); a
    # chunk of columns per entity costs about as much as three rows, whatever its length.
    Param(
        "batch",
        1000,
        "states sent to Rerun together at most, as a chunk of columns per entity (1 <= batch)",
        minimum=0,
        live=True,
        doc=(
            "states sent to Rerun together at most, as one chunk of columns per entity (at least 1); a batch is "
            "also sent when its oldest row has waited `flush_period`, on a time jump and on exit"
        ),
    ),
    Param(
        "flush_period",
        0.0,
        f"s of wall time a logged state waits at most before it is sent; 0 = by output: "
        f"{FLUSH_AGE_S:g} (a live viewer), {SAVE_FLUSH_AGE_S:g} for save",
        at_least=0.0,
        live=True,
        doc=(
            "s of wall time a logged state waits at most before it is sent; `0` = by output: 0.1 to a viewer (it "
            "updates at ~10 Hz), 10.0 for `save` (each send is a chunk per entity, and each chunk costs the file "
            "a header and an entry of its index)"
        ),
    ),
    Param("application_id", "stewart_ros", "Rerun application id", doc="Rerun application id"),
    # A visualiser lags behind a 1 kHz loop at times (a Rerun flush, a busy machine); depth 100 lost
    # 10-30 ms stretches of demo runs.
    Param(
        "queue_depth",
        1000,
        "messages queued per subscribed topic (reliable); what a stall of the logging "
        "can absorb before messages are missed",
        at_least=1,
        doc="messages queued per subscribed topic; what a stall of the logging can absorb before messages are missed",
    ),
]


# -- the typed, frozen parameters object of a node ----------------------------------------------------


def _frozen(value: Any) -> Any:
    """A checked value as the parameters object holds it: arrays as tuples of floats (immutable)."""
    return tuple(float(v) for v in value) if isinstance(value, np.ndarray) else value


def _field_type(p: Param) -> type:
    return tuple if isinstance(p.default, list) else type(p.default)


class NodeParameters:
    """The base of a node's parameters object (NodeInterface.Parameters): a frozen dataclass with one
    field per Param of the node's table, each checked by check_parameter, arrays as tuples of floats.
    It never changes: a live change makes a new one (``changed``), which the node swaps in whole."""

    TABLE: ClassVar[tuple[Param, ...]] = ()

    if TYPE_CHECKING:  # the fields are made from the table at import: a type checker sees them as Any

        def __getattr__(self, name: str) -> Any: ...

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> NodeParameters:
        """The parameters of ``values`` (by name; a name not given takes its default), each checked as
        the node checks it at start-up; ConfigError names the first bad one."""
        unknown = set(values) - {p.name for p in cls.TABLE}
        if unknown:
            raise ConfigError(f"parameter {sorted(unknown)[0]}: not a parameter of this node")
        return cls(**{p.name: _frozen(check_parameter(p, values.get(p.name, p.default))) for p in cls.TABLE})

    def changed(self, changes: Mapping[str, Any]) -> NodeParameters:
        """A new object with ``changes`` checked as at start-up; ConfigError names a bad value, or a
        read-only parameter (one that is not ``live``)."""
        by_name = {p.name: p for p in self.TABLE}
        checked = {}
        for name, value in changes.items():
            entry = by_name.get(name)
            if entry is None:
                raise ConfigError(f"parameter {name}: not a parameter of this node")
            if not entry.live:
                raise ConfigError(f"parameter {name}: cannot change at run time; restart the node")
            checked[name] = _frozen(check_parameter(entry, value))
        return dataclasses.replace(self, **checked)  # type: ignore[type-var]

    def as_dict(self) -> dict[str, Any]:
        """Name -> value, in the table's order."""
        return {p.name: getattr(self, p.name) for p in self.TABLE}


def parameters_type(class_name: str, table: Iterable[Param]) -> type[NodeParameters]:
    """The frozen dataclass of a table: a field per parameter, typed by its default and defaulting to it."""
    table = tuple(table)
    fields = [
        (p.name, _field_type(p), dataclasses.field(default=_frozen(check_parameter(p, p.default)))) for p in table
    ]
    return dataclasses.make_dataclass(
        class_name, fields, bases=(NodeParameters,), frozen=True, namespace={"TABLE": table}
    )


# -- each node's interface -----------------------------------------------------------------------------


@dataclass(frozen=True)
class SharedRow:
    """Parameters that msg_docs documents in one row of a node's table as another node's (the simulator's
    in-process controller's: "as `inverse_dynamics`"), with a note of what they do here."""

    names: tuple[str, ...]
    node: str
    note: str


@dataclass(frozen=True)
class NodeInterface:
    """A node's interface: its name, what it does (--help's summary), its parameters, and its topics
    (stewart_ros.contract's rows that name it). ``live_note`` adds to msg_docs' list of the
    parameters that change at run time; ``shared_rows`` are documented as another node's."""

    name: str
    summary: str
    parameters: tuple[Param, ...]
    live_note: str = ""
    shared_rows: tuple[SharedRow, ...] = ()
    Parameters: type[NodeParameters] = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        names = [p.name for p in self.parameters]
        repeated = {n for n in names if names.count(n) > 1}
        if repeated:
            raise ValueError(f"node {self.name}: parameters declared twice: {sorted(repeated)}")
        camel = "".join(part.title() for part in self.name.split("_"))
        object.__setattr__(self, "Parameters", parameters_type(f"{camel}Parameters", self.parameters))

    @property
    def live(self) -> frozenset[str]:
        """The parameters that may change while the node runs."""
        return frozenset(p.name for p in self.parameters if p.live)

    def parameter(self, name: str) -> Param:
        return next(p for p in self.parameters if p.name == name)

    @property
    def publications(self) -> tuple[contract.Topic, ...]:
        return tuple(t for t in contract.TOPICS if self.name in t.publishers)

    @property
    def subscriptions(self) -> tuple[contract.Subscription, ...]:
        return tuple(s for s in contract.SUBSCRIPTIONS if self.name in s.subscribers)


_CONTROLLER_SHARED = tuple(
    p.name for p in CONTROLLER_PARAMETERS if p.name != "max_jacobian_condition"
)  # the simulator documents max_jacobian_condition itself: it reports cond(J) with either controller

SIMULATOR = NodeInterface(
    contract.SIMULATOR,
    "Simulates the Stewart platform: subscribes leg_forces (or runs the computed-torque controller itself), "
    "publishes joint_states, platform/odom, platform/pose, platform/twist and /clock.",
    tuple(SIMULATOR_PARAMETERS),
    shared_rows=(
        SharedRow(
            _CONTROLLER_SHARED,
            contract.CONTROLLER,
            "used with `controller: computed_torque` only: the in-process controller's parameters "
            "(`wait_for_trajectory` in lockstep: no step until a trajectory or setpoint has arrived)",
        ),
    ),
)
INVERSE_DYNAMICS = NodeInterface(
    contract.CONTROLLER,
    "Leg forces by inverse dynamics (paper eq. 22) with computed-torque feedback: subscribes "
    "platform/trajectory, platform/pose_setpoint and platform/odom (or platform/pose and platform/twist); "
    "publishes leg_forces.",
    tuple(INVERSE_DYNAMICS_PARAMETERS),
    live_note="switching feedback on needs the node started with feedback on or `trigger: state`",
)
TRAJECTORY_PUBLISHER = NodeInterface(
    contract.TRAJECTORY,
    "Publishes one desired platform motion on platform/trajectory (transient local).",
    tuple(TRAJECTORY_PUBLISHER_PARAMETERS),
    live_note="the trajectory is made once, at start-up",
)
RERUN_VIZ = NodeInterface(
    contract.VIEWER,
    "Logs the state (platform/pose, platform/twist, joint_states), the commands (leg_forces) and the "
    "desired motion (platform/desired_pose, platform/desired_twist) to Rerun (3D view and plots), from the "
    "viewers' stream of these (viewer/...) where there is one.",
    tuple(RERUN_VIZ_PARAMETERS),
)
NODES = (SIMULATOR, INVERSE_DYNAMICS, TRAJECTORY_PUBLISHER, RERUN_VIZ)
BY_NODE = {node.name: node for node in NODES}
