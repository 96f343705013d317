"""The nodes' parameters as data, with no ROS: one table of Param rows per node, validated by
check_parameter. The nodes declare them (stewart_ros.ros.parameters); the sweeps
(stewart_ros.sweep) read the simulator's, which holds its in-process controller's, by name.

The simulator's table: PLATFORM_PARAMETERS (its platform), PLANT_PARAMETERS (the plant beyond the
paper's ideal mechanism: actuators, joint friction, sensors), CONTROLLER_PARAMETERS (the
computed-torque controller's, which the inverse-dynamics node declares too) and its own.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from stewart_ros.sim.actuators import ActuatorConfig
from stewart_ros.sim.sensors import SensorConfig
from stewart_ros.sim.simulation import INTEGRATORS


class ConfigError(ValueError):
    """A parameter or parameter file that makes the node unable to start; the message names it."""


@dataclass(frozen=True)
class Param:
    name: str
    default: Any
    description: str
    choices: tuple = ()
    minimum: float | None = None  # exclusive lower bound for numbers
    at_least: float | None = None  # inclusive lower bound for numbers
    maximum: float | None = None  # inclusive upper bound for numbers
    length: int | None = None  # required length of an array (empty allowed when default is empty)
    array_type: type = float  # element type of an array: what an empty default is declared as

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
    Param("platform_file", "", "platform YAML file; empty = the installed config/paper_platform.yaml"),
    Param(
        "payload",
        [],
        "payload fixed to the platform: [mass kg, cx, cy, cz m in the platform frame], optionally "
        "followed by [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] kg*m^2 about its centre of mass; empty = the platform file's; "
        "[0, 0, 0, 0] = none (docs/payload.md)",
    ),
]


PLANT_PARAMETERS = [
    Param("actuator_delay", 0.0, "s, transport delay of the leg force commands (whole physics steps)", at_least=0.0),
    Param(
        "actuator_time_constant",
        0.0,
        "s, first-order response of each leg's force to its command; 0 = at once",
        at_least=0.0,
    ),
    Param("actuator_rate_limit", 0.0, "N/s, fastest change of a leg's force; 0 = none", at_least=0.0),
    Param("actuator_min_force", [], "N per leg, the least force each actuator exerts; empty = no limit", length=6),
    Param("actuator_max_force", [], "N per leg, the greatest force each actuator exerts; empty = no limit", length=6),
    Param("joint_viscous_friction", 0.0, "N*s/m, viscous friction b l' in each leg's prismatic joint", at_least=0.0),
    Param(
        "joint_coulomb_friction",
        0.0,
        "N, Coulomb friction F_c tanh(l' / joint_coulomb_velocity) in each leg's prismatic joint",
        at_least=0.0,
    ),
    Param("joint_coulomb_velocity", 1e-3, "m/s, the leg rate over which the Coulomb friction builds up", minimum=0.0),
    Param(
        "sensor_seed", 0, "seed of the sensors' noise: a lockstep run with one seed is the same run again", at_least=0
    ),
    Param("sensor_length_noise", 0.0, "m, standard deviation of the measured leg lengths", at_least=0.0),
    Param("sensor_length_bias", [], "m per leg, added to the measured leg lengths; empty = none", length=6),
    Param("sensor_length_quantum", 0.0, "m, resolution of the measured leg lengths; 0 = none", at_least=0.0),
    Param("sensor_rate_noise", 0.0, "m/s, standard deviation of the measured leg rates", at_least=0.0),
    Param("sensor_position_noise", 0.0, "m, standard deviation per axis of the measured position", at_least=0.0),
    Param(
        "sensor_orientation_noise",
        0.0,
        "rad, standard deviation per axis of the measured orientation's error",
        at_least=0.0,
    ),
    Param("sensor_velocity_noise", 0.0, "m/s, standard deviation per axis of the measured velocity", at_least=0.0),
    Param(
        "sensor_angular_velocity_noise",
        0.0,
        "rad/s, standard deviation per axis of the measured angular velocity",
        at_least=0.0,
    ),
    Param("sensor_delay", 0.0, "s, age of the measured state when it is published (whole physics steps)", at_least=0.0),
]


def _floats(values) -> tuple[float, ...]:
    """Plain floats of a parameter's array (messages then show numbers, not numpy reprs)."""
    return tuple(float(v) for v in values)


def plant_config(p: dict) -> dict:
    """The SimulationConfig fields of these parameters (ValueError for values the cores refuse)."""
    actuators = ActuatorConfig(
        delay=p["actuator_delay"],
        time_constant=p["actuator_time_constant"],
        rate_limit=p["actuator_rate_limit"],
        min_force=_floats(p["actuator_min_force"]),
        max_force=_floats(p["actuator_max_force"]),
    )
    sensors = SensorConfig(
        seed=p["sensor_seed"],
        length_noise=p["sensor_length_noise"],
        length_bias=_floats(p["sensor_length_bias"]),
        length_quantum=p["sensor_length_quantum"],
        rate_noise=p["sensor_rate_noise"],
        position_noise=p["sensor_position_noise"],
        orientation_noise=p["sensor_orientation_noise"],
        velocity_noise=p["sensor_velocity_noise"],
        angular_velocity_noise=p["sensor_angular_velocity_noise"],
        delay=p["sensor_delay"],
    )
    return dict(
        actuators=actuators,
        sensors=sensors,
        viscous_friction=p["joint_viscous_friction"],
        coulomb_friction=p["joint_coulomb_friction"],
        coulomb_velocity=p["joint_coulomb_velocity"],
    )


CONTROLLER_PARAMETERS = [
    Param(
        "kp",
        2500.0,
        "1/s^2, proportional gain of the computed-torque law (0 with kd 0: feed-forward only)",
        at_least=0.0,
    ),
    Param("kd", 100.0, "1/s, derivative gain", at_least=0.0),
    Param("hold_position", [], "m, pose held before the first trajectory; empty = home", length=3),
    Param("hold_orientation", [0.0, 0.0, 0.0, 1.0], "quaternion x, y, z, w of the held pose", length=4),
    Param("setpoint_window", 5, "pose_setpoint samples fitted to estimate velocity and acceleration", minimum=0),
    Param("state_timeout", 0.1, "s: an older measured state is not used (feed-forward fallback)", minimum=0.0),
    Param(
        "wait_for_trajectory",
        False,
        "lockstep: no step (no command) until a trajectory or setpoint has arrived, "
        "so that a lockstep simulation starts with the motion, deterministically",
    ),
    Param(
        "max_jacobian_condition",
        500.0,
        "trajectories through poses with cond(J) above this are rejected "
        "(the paper's motions: 35-39; singular at a 90 deg turn about z)",
        minimum=1.0,
    ),
    Param(
        "max_state_speed",
        100.0,
        "m/s: a measured state moving faster is refused as a broken measurement "
        "(no platform of this kind moves so; under max_force for its whole stroke it reaches a few m/s)",
        minimum=0.0,
    ),
    Param("max_state_angular_speed", 1000.0, "rad/s: a measured state turning faster is refused", minimum=0.0),
    Param(
        "feedforward_wrench",
        [],
        "known external wrench on the platform, [fx, fy, fz (N), nx, ny, nz (N*m)] at "
        "the platform frame's origin in the base frame, left to itself by the forces; empty = none",
        length=6,
    ),
]
CONTROLLER_LIVE_PARAMETERS = {
    "kp",
    "kd",
    "state_timeout",
    "max_jacobian_condition",
    "max_state_speed",
    "max_state_angular_speed",
    "feedforward_wrench",
}

SIMULATOR_PARAMETERS = [
    *PLATFORM_PARAMETERS,
    Param("initial_position", [], "m, platform origin in the base frame; empty = the platform's home", length=3),
    Param("initial_orientation", [0.0, 0.0, 0.0, 1.0], "quaternion x, y, z, w", length=4),
    Param(
        "mode",
        "realtime",
        "realtime: paced by the wall clock; lockstep: one control_period per leg_forces message "
        "(or, with controller computed_torque, as fast as it goes)",
        choices=("realtime", "lockstep"),
    ),
    Param(
        "controller",
        "external",
        "external: leg_forces from another node; computed_torque: the inverse-dynamics "
        "controller in this process (its parameters below), taking platform/trajectory and platform/pose_setpoint",
        choices=("external", "computed_torque"),
    ),
    Param("physics_step", 0.001, "s, fixed integration step", minimum=0.0),
    Param("integrator", "rk4", "integration scheme", choices=INTEGRATORS),
    Param(
        "control_period",
        0.001,
        "s, simulated time advanced per command (lockstep; the in-process controller's period)",
        minimum=0.0,
    ),
    Param("publish_rate", 1000.0, "Hz, state publishing in realtime mode", minimum=0.0),
    Param("real_time_factor", 1.0, "simulated seconds per wall-clock second (realtime mode)", minimum=0.0),
    Param("command_timeout", 0.1, "s of simulated time after which a command is stale (realtime mode)", minimum=0.0),
    Param(
        "wrench_timeout", 0.0, "s of simulated time a platform/wrench is applied; 0 = until the next one", at_least=0.0
    ),
    Param("timeout_policy", "zero", "forces when the command is stale", choices=("zero", "hold")),
    Param("force_limit_policy", "clamp", "a force beyond the platform's max_force", choices=("clamp", "reject")),
    Param(
        "hold_until_first_command",
        True,
        "keep the platform locked at its initial pose until the first valid "
        "command (realtime: simulated time runs; lockstep: it advances one held period at a time for a controller "
        "on simulation time)",
    ),
    *PLANT_PARAMETERS,
    Param("publish_clock", True, "publish /clock with the simulation time"),
    Param(
        "lockstep_resend_period",
        0.2,
        "s of wall time: lockstep re-sends the state while no command arrives",
        minimum=0.0,
    ),
    *CONTROLLER_PARAMETERS,
    Param("base_frame", "base", "frame id of the base"),
    Param("platform_frame", "platform", "frame id of the platform"),
    Param(
        "viewer_rate",
        20.0,
        "Hz of wall time: platform/markers and description/joint_states for RViz and "
        "Foxglove, while subscribed; 0 = off",
        at_least=0.0,
    ),
    Param(
        "viewer_stream_rate",
        100.0,
        "Hz of simulation time: the viewer/ topics (the state, the commands applied "
        "and, with controller computed_torque, the desired motion, for rerun_viz), while subscribed; 0 = off",
        at_least=0.0,
    ),
]

# What can change while the simulation runs; the rest needs a restart.
SIMULATOR_LIVE_PARAMETERS = {
    "command_timeout",
    "wrench_timeout",
    "timeout_policy",
    "force_limit_policy",
    "real_time_factor",
    "publish_rate",
    "payload",
    *CONTROLLER_LIVE_PARAMETERS,
}
