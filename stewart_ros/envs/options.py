"""The options of the stewart_ros environments (keyword arguments of gymnasium.make), checked once, and
what an episode draws from its generator at reset: the reference, the payload, the external wrench and
the domain randomisation.

Every option and range is in SI units; the README's tables list them with their defaults per task.
An unknown option, a value of the wrong kind or out of its range raises ValueError naming it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from stewart_ros.envs.references import random_reference
from stewart_ros.envs.reward import RewardWeights
from stewart_ros.envs.spaces import ACTIONS
from stewart_ros.model.layout import pack_loads
from stewart_ros.model.platform import Platform, default_platform_path, load_platform
from stewart_ros.model.trajectories import stationary
from stewart_ros.sim.actuators import ActuatorConfig
from stewart_ros.sim.sensors import SensorConfig

TASKS = ("track", "hold")
INTEGRATORS = ("rk4", "semi-implicit")

# Domain randomisation: each range (low, high) is drawn uniformly at every reset, in this order (the
# order the generator is consumed in), and stays for the episode. (0, 0) or absent: off.
RANDOMIZATION = {
    "actuator_time_constant": "s, first-order lag of every actuator's force (actuator lag)",
    "viscous_friction": "N*s/m, b in each leg's prismatic joint",
    "coulomb_friction": "N, F_c of F_c tanh(l' / 1 mm/s) in each leg's joint",
    "position_noise": "m, standard deviation per axis of the measured position",
    "orientation_noise": "rad, standard deviation per axis of the measured orientation",
    "velocity_noise": "m/s, per axis of the measured velocity",
    "angular_velocity_noise": "rad/s, per axis of the measured angular velocity",
    "length_noise": "m, of each measured leg length",
    "rate_noise": "m/s, of each measured leg rate",
    "sensor_delay": "s, age of the measurement, rounded to whole control periods",
}
HOLD_RANDOMIZATION = {
    "actuator_time_constant": (0.0, 2e-3),
    "viscous_friction": (0.0, 2.0),
    "coulomb_friction": (0.0, 0.2),
    "position_noise": (0.0, 2e-5),
    "orientation_noise": (0.0, 1e-4),
    "velocity_noise": (0.0, 1e-3),
    "angular_velocity_noise": (0.0, 1e-2),
    "sensor_delay": (0.0, 2e-3),
}
# The payload's inertia about its centre of mass: a uniform cube of this side (m), of the drawn mass.
PAYLOAD_SIDE = 0.1


@dataclass(frozen=True)
class EnvOptions:
    """The options of an environment, as gymnasium.make takes them (see the README's table)."""

    task: str = "track"
    platform: Any = None  # a Platform, a platform YAML file, or None for the paper's
    duration: float = 2.0  # s of an episode: truncated after duration / (control_period * frame_skip) steps
    control_period: float = 1e-3  # s each command is held (a whole number of ns)
    frame_skip: int = 1  # control periods per env step (the action held over them)
    physics_step: float = 1e-3  # s, the integrator's step (the last of a period shortened)
    integrator: str = "rk4"
    action: str = "force"  # "force": N; "normalized": [-1, 1] times max_force
    residual: bool = False  # the action adds to the computed-torque forces
    kp: float = 2500.0  # 1/s^2, of the computed-torque controller (residual, and info["computed_torque"])
    kd: float = 100.0  # 1/s
    tracking_weight: float = 1.0
    position_scale: float = 5e-3  # m
    orientation_scale: float = 2e-2  # rad
    effort_weight: float = 1.0
    reference: Any = None  # track: a motion t -> TrajectorySample, or a SampledTrajectory; None: random
    reference_position_amplitude: float = 0.015  # m, bound of each position coordinate's excursion
    reference_orientation_amplitude: float = 0.05  # rad, of each rotation-vector coordinate's
    reference_frequency: tuple = (0.2, 1.0)  # Hz, range of the sines' frequencies
    disturbance_force: float = 0.0  # N: each axis of the external force uniform in [-it, it] (base frame)
    disturbance_torque: float = 0.0  # N*m: each axis of the external torque
    payload_mass: tuple = (0.0, 0.0)  # kg, range of the payload's mass
    payload_com: float = 0.0  # m: each axis of the payload's centre of mass (platform frame) in [-it, it]
    randomization: dict = field(default_factory=dict)  # RANDOMIZATION name -> (low, high)

    @property
    def weights(self) -> RewardWeights:
        return RewardWeights(self.tracking_weight, self.position_scale, self.orientation_scale, self.effort_weight)

    @property
    def control_ns(self) -> int:
        return round(self.control_period * 1e9)

    @property
    def horizon(self) -> int:
        """Env steps of an episode."""
        return max(int(math.floor(self.duration / (self.control_period * self.frame_skip) + 1e-9)), 1)


def task_defaults(task: str) -> dict:
    """The options that differ from EnvOptions' defaults for a task."""
    if task == "hold":
        return {
            "task": "hold",
            "disturbance_force": 3.0,
            "disturbance_torque": 0.2,
            "payload_mass": (0.0, 1.0),
            "payload_com": 0.02,
            "randomization": dict(HOLD_RANDOMIZATION),
        }
    return {"task": "track"}


def _number(name: str, value, low: float = -math.inf, *, above: bool = False) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float, np.integer, np.floating))
        or not math.isfinite(value)
    ):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    if value < low or (above and value == low):
        raise ValueError(f"{name}: expected a number {'>' if above else '>='} {low}, got {value!r}")
    return float(value)


def _range(name: str, value) -> tuple[float, float]:
    try:
        low, high = value
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a range (low, high), got {value!r}") from None
    low, high = _number(name, low, 0.0), _number(name, high, 0.0)
    if low > high:
        raise ValueError(f"{name}: low {low} above high {high}")
    return low, high


def make_options(task: str, given: dict) -> EnvOptions:
    """EnvOptions of ``task`` with the given options over its defaults, checked (ValueError naming the
    option)."""
    if task not in TASKS:
        raise ValueError(f"task: expected one of {', '.join(TASKS)}, got {task!r}")
    names = {f.name for f in dataclasses.fields(EnvOptions)} - {"task"}
    unknown = sorted(set(given) - names)
    if unknown:
        raise ValueError(
            f"unknown option{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; "
            f"expected some of {', '.join(sorted(names))}"
        )
    values = {**task_defaults(task), **given}
    if task == "hold" and values.get("reference") is not None:
        raise ValueError("reference: Hold-v0 holds the home pose; give a reference to Track-v0")
    for name in ("duration", "control_period", "physics_step", "position_scale", "orientation_scale"):
        if name in values:
            values[name] = _number(name, values[name], 0.0, above=True)
    for name in (
        "kp",
        "kd",
        "tracking_weight",
        "effort_weight",
        "reference_position_amplitude",
        "reference_orientation_amplitude",
        "disturbance_force",
        "disturbance_torque",
        "payload_com",
    ):
        if name in values:
            values[name] = _number(name, values[name], 0.0)
    frame_skip = values.get("frame_skip", 1)
    if isinstance(frame_skip, bool) or not isinstance(frame_skip, (int, np.integer)) or frame_skip < 1:
        raise ValueError(f"frame_skip: expected a whole number >= 1, got {frame_skip!r}")
    if values.get("action", "force") not in ACTIONS:
        raise ValueError(f"action: expected one of {', '.join(ACTIONS)}, got {values['action']!r}")
    if not isinstance(values.get("residual", False), (bool, np.bool_)):
        raise ValueError(f"residual: expected True or False, got {values['residual']!r}")
    if values.get("integrator", "rk4") not in INTEGRATORS:
        raise ValueError(f"integrator: expected one of {', '.join(INTEGRATORS)}, got {values['integrator']!r}")
    for name in ("control_period", "physics_step"):
        if name in values and abs(values[name] * 1e9 - round(values[name] * 1e9)) > 1e-6:
            raise ValueError(f"{name}: expected a whole number of ns, got {values[name]!r} s")
    if "reference_frequency" in values:
        low, high = _range("reference_frequency", values["reference_frequency"])
        if low <= 0:
            raise ValueError(f"reference_frequency: expected frequencies > 0 Hz, got {values['reference_frequency']!r}")
        values["reference_frequency"] = (low, high)
    if "payload_mass" in values:
        values["payload_mass"] = _range("payload_mass", values["payload_mass"])
    randomization = values.get("randomization") or {}
    if not isinstance(randomization, dict):
        raise ValueError(f"randomization: expected a dict of name: (low, high), got {randomization!r}")
    unknown = sorted(set(randomization) - set(RANDOMIZATION))
    if unknown:
        raise ValueError(f"randomization: unknown {', '.join(unknown)}; expected some of {', '.join(RANDOMIZATION)}")
    values["randomization"] = {
        name: _range(f"randomization {name}", randomization[name]) for name in RANDOMIZATION if name in randomization
    }
    reference = values.get("reference")
    if reference is not None and not callable(reference):
        raise ValueError(
            f"reference: expected a motion t -> TrajectorySample or a SampledTrajectory, got {reference!r}"
        )
    platform = values.get("platform")
    if platform is None or isinstance(platform, (str, Path)):
        values["platform"] = load_platform(platform or default_platform_path())
    elif not isinstance(platform, Platform):
        raise ValueError(f"platform: expected a Platform, a platform file or None, got {platform!r}")
    return EnvOptions(**values)


class Episode(NamedTuple):
    """What one episode runs on, drawn at reset."""

    plant: Platform  # the simulated platform, with its payload
    loads: np.ndarray  # (LOADS_SIZE,): the external wrench (base frame) and the joints' friction
    actuators: ActuatorConfig
    sensors: SensorConfig
    reference: Any  # t -> TrajectorySample, or a SampledTrajectory


def draw_episode(options: EnvOptions, rng: np.random.Generator, reference=None) -> Episode:
    """The episode's plant and reference, from ``rng`` in a fixed order: the randomisation ranges
    (RANDOMIZATION's order), the payload's mass and centre of mass, the wrench's force and torque, the
    random reference. ``reference``: this episode's given one (reset's options), else the option's."""
    drawn = {name: float(rng.uniform(low, high)) for name, (low, high) in options.randomization.items()}
    platform: Platform = options.platform
    low, high = options.payload_mass
    mass = float(rng.uniform(low, high)) if high > 0 else 0.0
    com = rng.uniform(-options.payload_com, options.payload_com, 3) if options.payload_com > 0 else np.zeros(3)
    force = (
        rng.uniform(-options.disturbance_force, options.disturbance_force, 3)
        if options.disturbance_force
        else np.zeros(3)
    )
    torque = (
        rng.uniform(-options.disturbance_torque, options.disturbance_torque, 3)
        if options.disturbance_torque
        else np.zeros(3)
    )
    plant = platform
    if mass > 0:
        plant = platform.replace(
            payload_mass=mass, payload_com=com, payload_inertia=np.eye(3) * mass * PAYLOAD_SIDE**2 / 6.0
        )
    loads = pack_loads(
        np.concatenate([force, torque]), None, drawn.get("viscous_friction", 0.0), drawn.get("coulomb_friction", 0.0)
    )
    actuators = ActuatorConfig(time_constant=drawn.get("actuator_time_constant", 0.0))
    periods = round(drawn.get("sensor_delay", 0.0) / options.control_period)
    sensors = SensorConfig(
        **{
            name: drawn.get(name, 0.0)
            for name in (
                "position_noise",
                "orientation_noise",
                "velocity_noise",
                "angular_velocity_noise",
                "length_noise",
                "rate_noise",
            )
        },
        delay=periods * options.control_ns * 1e-9,
    )
    reference = reference if reference is not None else options.reference
    if reference is None:
        if options.task == "hold":
            reference = stationary(platform.home_position, np.eye(3))
        else:
            reference = random_reference(
                rng,
                platform.home_position,
                options.reference_position_amplitude,
                options.reference_orientation_amplitude,
                options.reference_frequency,
                options.duration,
            )
    return Episode(plant, loads, actuators, sensors, reference)
