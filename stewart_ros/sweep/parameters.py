"""What a sweep can vary, by name, and how a run's values become stewart_ros.simulate's arguments.

Three kinds of name:

* a parameter of the simulator node (msg_docs/README.md), its in-process controller's included:
  ``kp``, ``kd``, ``control_period``, ``physics_step``, ``integrator``, ``force_limit_policy``,
  ``payload``, ``initial_position``, ``initial_orientation``, ``feedforward_wrench`` and every
  ``actuator_*``, ``joint_*`` and ``sensor_*`` (but ``sensor_seed``: the sweep seeds its runs). Its value
  is checked against the node's own table (node_table: type, range, length), as the node checks it.
  The node's other parameters (its clock, topics, frames, timeouts) do nothing offline: naming one is
  an error. An element of an array parameter is ``name.i`` (from 0), or ``x``, ``y``, ``z`` for a
  position, ``fx`` ... ``nz`` for a wrench; the array's other elements are its value in ``fixed``.
* a field of the platform file by its dotted path: ``platform_mass``, ``max_force``,
  ``payload.mass``, ``payload.com.x``, ``payload.inertia.xy`` (both xy and yx), ``gravity.z``,
  ``home_position.z``, ``base_points.3.x``, ... (an absent payload: zero mass, centre of mass at the
  origin, zero inertia). It changes the platform the controller models too; with a ``plant.`` prefix
  (``plant.payload.mass``) only the simulated one: the controller keeps the file's (an uncertain payload).
* ``wrench`` ([fx, fy, fz, nx, ny, nz], N and N*m at the platform frame's origin, held over the run:
  what platform/wrench carries) and ``wrench_frame`` (``base`` or ``platform``).
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

import numpy as np

from stewart_ros.model.platform import Platform, PlatformError, payload_fields, payload_from_values
from stewart_ros.model.rotations import quaternion_to_matrix
from stewart_ros.model.state import PlatformState
from stewart_ros.node_parameters import SIMULATOR_PARAMETERS, ConfigError, Param, check_parameter
from stewart_ros.sim.actuators import ActuatorConfig
from stewart_ros.sim.sensors import SensorConfig


class SpecError(ValueError):
    """A sweep spec the sweep cannot run; the message names the key."""


def node_table() -> dict[str, Param]:
    """The simulator node's parameters by name (its in-process controller's among them): the one place
    the sweep reads the nodes' declarations."""
    return {p.name: p for p in SIMULATOR_PARAMETERS}


# The node's parameters a run takes, and where they go. The others do nothing offline.
_SIMULATE = {
    "kp": "kp",
    "kd": "kd",
    "control_period": "control_period",
    "physics_step": "physics_step",
    "integrator": "integrator",
    "force_limit_policy": "force_limit_policy",
    "joint_viscous_friction": "viscous_friction",
    "joint_coulomb_friction": "coulomb_friction",
    "joint_coulomb_velocity": "coulomb_velocity",
}
_ACTUATOR = {
    "actuator_delay": "delay",
    "actuator_time_constant": "time_constant",
    "actuator_rate_limit": "rate_limit",
    "actuator_min_force": "min_force",
    "actuator_max_force": "max_force",
}
_SENSOR = {
    "sensor_length_noise": "length_noise",
    "sensor_length_bias": "length_bias",
    "sensor_length_quantum": "length_quantum",
    "sensor_rate_noise": "rate_noise",
    "sensor_position_noise": "position_noise",
    "sensor_orientation_noise": "orientation_noise",
    "sensor_velocity_noise": "velocity_noise",
    "sensor_angular_velocity_noise": "angular_velocity_noise",
    "sensor_delay": "delay",
}
_STATE = {"payload", "initial_position", "initial_orientation", "feedforward_wrench"}
TAKEN = set(_SIMULATE) | set(_ACTUATOR) | set(_SENSOR) | _STATE
WHY_NOT = {
    "sensor_seed": "the sweep seeds each run's sensors itself (the spec's seed; see seed_index)",
    "platform_file": "the spec's platform: names the platform file",
}
SWEEP_ONLY = {
    "wrench": Param(
        "wrench", [], "N, N*m: external wrench at the platform frame's origin, held over the run", length=6
    ),
    "wrench_frame": Param("wrench_frame", "base", "frame of the wrench", choices=("base", "platform")),
}
_COMPONENTS = {3: ("x", "y", "z"), 6: ("fx", "fy", "fz", "nx", "ny", "nz")}
_INERTIA = {"xx": (0, 0), "yy": (1, 1), "zz": (2, 2), "xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}
_PLATFORM_SCALARS = (
    "platform_mass",
    "cylinder_mass",
    "piston_mass",
    "cylinder_com_distance",
    "piston_com_distance",
    "leg_transverse_inertia",
    "min_leg_length",
    "max_leg_length",
    "max_force",
)
_PLATFORM_ARRAYS = {
    "base_points": (6, 3),
    "platform_points": (6, 3),
    "platform_inertia": (3, 3),
    "gravity": (3,),
    "home_position": (3,),
    "payload.com": (3,),
    "payload.inertia": (3, 3),
}


@dataclasses.dataclass(frozen=True)
class Key:
    """A name a spec varies, resolved: ``kind`` "node" (node parameter ``name``, element ``index`` or
    None), "platform" (field ``name``, element ``index`` (a tuple) or None; ``plant_only``) or "sweep"."""

    text: str
    kind: str
    name: str
    index: tuple | int | None = None
    plant_only: bool = False

    @property
    def scalar(self) -> bool:
        """Whether its values are numbers (what random: can draw)."""
        if self.kind == "platform":
            return self.index is not None or self.name in _PLATFORM_SCALARS or self.name == "payload.mass"
        table = SWEEP_ONLY if self.kind == "sweep" else node_table()
        default = table[self.name].default
        return self.index is not None or (isinstance(default, (int, float)) and not isinstance(default, bool))


def resolve_key(text: str) -> Key:
    """The Key of a name in a spec; SpecError naming it for one the sweep does not take."""
    if not isinstance(text, str) or not text:
        raise SpecError(f"parameter names are strings, got {text!r}")
    table = node_table()
    plant_only = text.startswith("plant.")
    path = text[len("plant.") :] if plant_only else text
    platform = _platform_key(text, path, plant_only)
    if platform is not None:
        return platform
    if plant_only:
        raise SpecError(f"{text}: plant. takes a field of the platform file (e.g. plant.payload.mass)")
    name, _, element = path.partition(".")
    if name in SWEEP_ONLY or name in table:
        param = SWEEP_ONLY.get(name) or table[name]
        if name in table and name not in TAKEN:
            why = WHY_NOT.get(
                name, "it does nothing in an offline run (it is the node's clock, topics, frames or timeouts)"
            )
            raise SpecError(f"{text}: the simulator's parameter {name} cannot be swept: {why}")
        index = None
        if element:
            if param.length is None:
                raise SpecError(f"{text}: {name} is not an array")
            index = _element(text, element, param.length)
        return Key(text, "sweep" if name in SWEEP_ONLY else "node", name, index)
    raise SpecError(
        f"unknown parameter {text}: expected a parameter of the simulator ({', '.join(sorted(TAKEN))}), "
        "wrench, wrench_frame, or a field of the platform file by its dotted path (payload.mass, payload.com.x, "
        "platform_mass, max_force, ...)"
    )


_PLATFORM_UNITS = {
    "platform_mass": "kg",
    "cylinder_mass": "kg",
    "piston_mass": "kg",
    "payload.mass": "kg",
    "cylinder_com_distance": "m",
    "piston_com_distance": "m",
    "leg_transverse_inertia": "kg*m^2",
    "min_leg_length": "m",
    "max_leg_length": "m",
    "max_force": "N",
    "base_points": "m",
    "platform_points": "m",
    "platform_inertia": "kg*m^2",
    "gravity": "m/s^2",
    "home_position": "m",
    "payload.com": "m",
    "payload.inertia": "kg*m^2",
}
_DESCRIBED_UNIT = re.compile(r"^(N\*s/m|N\*m|N/s|N|m/s|m|s|rad/s|rad|Hz|1/s\^2|1/s|kg)\b")


def unit(key: Key) -> str:
    """The key's unit (SI), from the platform file's fields or the node's description; "" for none."""
    if key.kind == "platform":
        return _PLATFORM_UNITS.get(key.name, "")
    param = (SWEEP_ONLY if key.kind == "sweep" else node_table())[key.name]
    match = _DESCRIBED_UNIT.match(param.description)
    return match.group(1) if match else ""


def _element(text: str, element: str, length: int) -> int:
    names = _COMPONENTS.get(length, ())
    if element in names:
        return names.index(element)
    if re.fullmatch(r"\d+", element) and int(element) < length:
        return int(element)
    raise SpecError(
        f"{text}: element {element!r}: expected 0 to {length - 1}" + (f" or {', '.join(names)}" if names else "")
    )


def _platform_key(text: str, path: str, plant_only: bool) -> Key | None:
    if path in _PLATFORM_SCALARS or path == "payload.mass":
        return Key(text, "platform", path, None, plant_only)
    for name, shape in _PLATFORM_ARRAYS.items():
        if path == name:
            return Key(text, "platform", name, None, plant_only)
        if path.startswith(name + "."):
            rest = path[len(name) + 1 :]
            if shape == (3, 3):
                if rest not in _INERTIA:
                    raise SpecError(f"{text}: element {rest!r}: expected one of {', '.join(_INERTIA)}")
                return Key(text, "platform", name, _INERTIA[rest], plant_only)
            parts = rest.split(".")
            if len(parts) != len(shape):
                raise SpecError(
                    f"{text}: {name} has shape {shape}: give {len(shape)} indices (from 0; x, y, z for the last)"
                )
            index = tuple(_element(text, part, size) for part, size in zip(parts, shape))
            return Key(text, "platform", name, index, plant_only)
    return None


def check_value(key: Key, value) -> Any:
    """The value converted and checked against the key's declaration (the node's range and type, or the
    platform field's shape); SpecError naming the key. A platform field's physics (a positive mass, an
    inertia that is one) is checked where a run's platform is made (RunBuilder)."""
    try:
        if key.kind == "platform":
            if key.index is not None or key.name in _PLATFORM_SCALARS or key.name == "payload.mass":
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                    raise SpecError(f"{key.text}: expected a finite number, got {value!r}")
                return float(value)
            array = np.asarray(value, dtype=float)
            if array.shape != _PLATFORM_ARRAYS[key.name] or not np.all(np.isfinite(array)):
                raise SpecError(
                    f"{key.text}: expected finite numbers of shape {_PLATFORM_ARRAYS[key.name]}, got {value!r}"
                )
            return array.tolist()
        param = (SWEEP_ONLY if key.kind == "sweep" else node_table())[key.name]
        if key.index is not None:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise SpecError(f"{key.text}: expected a finite number, got {value!r}")
            return float(value)
        checked = check_parameter(param, value)
        return checked.tolist() if isinstance(checked, np.ndarray) else checked
    except (ConfigError, TypeError, ValueError) as error:
        if isinstance(error, SpecError):
            raise
        raise SpecError(f"{key.text}: {str(error).removeprefix(f'parameter {key.name}: ')}") from None


@dataclasses.dataclass
class RunInputs:
    """One run's arguments of stewart_ros.simulate beyond the trajectory, duration and seed."""

    platform: Platform
    controller_platform: Platform
    initial_state: PlatformState | None
    actuators: ActuatorConfig
    sensors: SensorConfig
    wrench: np.ndarray | None
    simulate: dict

    def arguments(self) -> dict:
        return dict(
            self.simulate,
            platform=self.platform,
            controller_platform=self.controller_platform,
            initial_state=self.initial_state,
            actuators=self.actuators,
            sensors=self.sensors,
            wrench=self.wrench,
            wrench_frame=self.simulate.get("wrench_frame", "base"),
        )


class RunBuilder:
    """Makes each run's RunInputs from its values by Key, on the spec's platform; platforms made once
    per distinct set of field values (a grid has few)."""

    def __init__(self, platform: Platform):
        self.platform = platform
        self._platforms: dict = {}

    def _platform(self, changes: dict) -> Platform:
        """The spec's platform with fields changed ({field path: value}), validated (PlatformError)."""
        key = tuple(sorted((name, repr(value)) for name, value in changes.items()))
        if key not in self._platforms:
            if len(self._platforms) > 256:  # a random sweep: one per run, not to be kept
                self._platforms.clear()
            fields: dict[str, Any] = {}
            payload = {
                "mass": self.platform.payload_mass,
                "com": np.array(self.platform.payload_com),
                "inertia": np.array(self.platform.payload_inertia),
            }
            touched_payload = set()
            for name, value in changes.items():
                if name.startswith("payload."):
                    payload[name[len("payload.") :]] = value
                    touched_payload.add(name[len("payload.") :])
                elif name in _PLATFORM_ARRAYS:
                    array = np.array(value, dtype=float)
                    array.setflags(write=False)  # as platform_from_dict makes them
                    fields[name] = array
                else:
                    fields[name] = float(value)
            if touched_payload == {"mass"}:  # a Monte Carlo of the mass: the platform's com and inertia stand
                mass = float(payload["mass"])
                if not math.isfinite(mass):
                    raise PlatformError(f"payload.mass: must be finite, got {mass!r}")
                fields["payload_mass"] = mass
            elif touched_payload:
                fields.update(payload_fields(payload["mass"], payload["com"], payload["inertia"]))
            self._platforms[key] = self.platform.replace(**fields)
        return self._platforms[key]

    def build(self, values: dict[Key, Any]) -> RunInputs:
        """The run of these values (keys of one spec, checked by check_value); PlatformError or ValueError
        for a combination the platform or the simulation refuses."""
        node: dict[str, Any] = {}
        elements: dict[str, dict[int, float]] = {}
        both, plant = {}, {}
        for key, value in values.items():
            if key.kind == "platform":
                target = plant if key.plant_only else both
                if key.index is None:
                    target[key.name] = value
                else:
                    base = target.get(key.name)
                    if base is None:
                        base = np.array(_field_of(self.platform, key.name), dtype=float)
                    base = np.array(base, dtype=float)
                    base[key.index] = value
                    if key.name.endswith("inertia") and isinstance(key.index, tuple) and key.index[0] != key.index[1]:
                        base[key.index[::-1]] = value  # symmetric
                    target[key.name] = base
            elif key.index is not None:
                elements.setdefault(key.name, {})[key.index] = value
            else:
                node[key.name] = value
        for name, items in elements.items():
            table = SWEEP_ONLY if name in SWEEP_ONLY else node_table()
            base = list(node.get(name, table[name].default))
            if not base:
                raise SpecError(
                    f"{name}.{next(iter(items))}: give the whole {name} in fixed: first (its default is empty)"
                )
            for index, value in items.items():
                base[index] = value
            node[name] = base
        model = self._platform(both) if both else self.platform
        simulated = self._platform({**both, **plant}) if plant else model
        if "payload" in node and len(node["payload"]):
            payload = payload_from_values(node["payload"])
            simulated, model = simulated.replace(**payload), model.replace(**payload)
        return self._inputs(node, simulated, model)

    def _inputs(self, node: dict, plant: Platform, model: Platform) -> RunInputs:
        simulate = {target: node[name] for name, target in _SIMULATE.items() if name in node}
        actuators = ActuatorConfig(
            **{
                target: tuple(node[name]) if isinstance(node[name], list) else node[name]
                for name, target in _ACTUATOR.items()
                if name in node
            }
        )
        sensors = SensorConfig(
            **{
                target: tuple(node[name]) if isinstance(node[name], list) else node[name]
                for name, target in _SENSOR.items()
                if name in node
            }
        )
        if len(node.get("feedforward_wrench", [])):
            simulate["feedforward_wrench"] = np.array(node["feedforward_wrench"], dtype=float)
        wrench = np.array(node["wrench"], dtype=float) if len(node.get("wrench", [])) else None
        if "wrench_frame" in node:
            simulate["wrench_frame"] = node["wrench_frame"]
        initial = None
        if "initial_position" in node or "initial_orientation" in node:
            position = np.array(node.get("initial_position") or plant.home_position, dtype=float)
            x, y, z, w = node.get("initial_orientation", [0.0, 0.0, 0.0, 1.0])
            if not math.isclose(math.sqrt(x * x + y * y + z * z + w * w), 1.0, abs_tol=1e-6):
                raise SpecError(f"initial_orientation: not a unit quaternion: {[x, y, z, w]}")
            initial = PlatformState.at_rest(position, quaternion_to_matrix(np.array([w, x, y, z])))
        return RunInputs(plant, model, initial, actuators, sensors, wrench, simulate)


def _field_of(platform: Platform, name: str):
    if name.startswith("payload."):
        return getattr(platform, "payload_" + name[len("payload.") :])
    return getattr(platform, name)


__all__ = [
    "Key",
    "PlatformError",
    "RunBuilder",
    "RunInputs",
    "SpecError",
    "check_value",
    "node_table",
    "resolve_key",
    "unit",
]
