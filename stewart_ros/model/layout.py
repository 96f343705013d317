"""The packed arrays the compiled kernels take, by name: one layout per array, written once.

A kernel takes flat float64 arrays, not objects (numba's cost of a call grows with the number of its
arguments, and a batch is then a 2-D array with one row per run). Their layouts:

* ``STATE`` (STATE_SIZE = 18): the platform's state, as PlatformState holds it: position (m),
  rotation (3 x 3, row major), velocity (m/s) of {B}'s origin and angular velocity (rad/s), base frame.
* ``SAMPLE`` (SAMPLE_SIZE = 24): a desired motion at one time: the state's fields, then the
  acceleration (m/s^2) and the angular acceleration (rad/s^2). Its first STATE_SIZE numbers are a state.
* ``POINT`` (POINT_SIZE = 25): a trajectory's point: its time (s), then a sample.
* ``PLATFORM`` (PLATFORM_SIZE = 60): the platform's constants (stewart_ros.model.dynamics.packed_constants):
  geometry, masses and inertias (the payload's included), gravity, stroke limits and force limit;
  nothing that changes while it runs.
* ``LOADS`` (LOADS_SIZE = 15): what acts on the mechanism besides its actuators, an input of every
  step: an external wrench at {B}'s origin, [f; n] (N, N*m), given in {A} and in {B} (turning with the
  platform), and the friction in the legs' prismatic joints, b l' + F_c tanh(l' / v_c). A change of
  wrench writes these numbers and repacks nothing else (pack_loads, or the fields in place).
* ``ACTUATOR`` (ACTUATOR_SIZE = 15): the legs' actuators between command and leg
  (stewart_ros.sim.actuators): transport delay, first-order time constant, rate limit, force limits.
* ``SENSOR`` (SENSOR_SIZE = 14): what the sensors add to the true state (stewart_ros.sim.sensors):
  delay, the noise's standard deviations, the length sensors' bias and resolution. The noise itself
  is drawn outside the kernels, from each run's numpy Generator, and passed to them.
* ``CONTROL`` (CONTROL_SIZE = 5): a closed-loop run's timing and gains (stewart_ros.sim.batch):
  control period, physics step, the computed-torque gains and what beyond max_force does.

Each layout is a NamedTuple of its fields, in order: a ``slice`` for a vector or a matrix (flat, row
major; ``shape`` says its shape), an ``int`` index for a scalar. The same names index numpy arrays
(``states[:, STATE.velocity]``, any leading dimensions) and numba kernels: numba freezes a module's
global tuples as compile-time constants, so ``x[STATE.rotation]``, ``constants[PLATFORM.mass]`` and
``constants[PLATFORM.base_points.start + 3 * i]`` compile to the code of the literal indices (numba 0.68).

For a batch of runs each of these is a 2-D C-contiguous array (B, SIZE): row b is run b's array,
the view a single-run kernel takes (``constants[b]``, ``loads[b]``, ``states[b]``). numba compiles a
kernel once per argument type, and a read-only array is a type of its own: constants are read-only
(packed_constants' cached arrays; a batch's after ``setflags(write=False)``), loads and states
writable, so that every caller runs the specializations the warm-up has compiled.

``fields`` (views of every field, any leading dimensions) loops over the layout in Python, ~2 us a
call: a path that runs every step indexes the fields it needs by name instead.
"""

from __future__ import annotations

import functools
import typing
from typing import Any, NamedTuple, TypeVar

import numpy as np

_Layout = TypeVar("_Layout")


def _laid_out(layout: type[_Layout], **sizes: int) -> tuple[_Layout, int]:
    """The layout with its fields one after another in the order the class declares them (each of
    the given size, a scalar for 1), and its size. Written so that no offset is written by hand."""
    names: tuple[str, ...] = layout._fields  # type: ignore[attr-defined]  # a NamedTuple class
    if list(sizes) != list(names):
        raise TypeError(f"{layout.__name__}: sizes for {list(sizes)}, fields {list(names)}")
    types = typing.get_type_hints(layout)
    offset, fields = 0, []
    for name, size in sizes.items():
        scalar = types[name] is int
        if scalar != (size == 1):
            raise TypeError(f"{layout.__name__}.{name}: a scalar is an int field of size 1, a vector a slice")
        fields.append(offset if scalar else slice(offset, offset + size))
        offset += size
    return layout(*fields), offset  # type: ignore[call-arg]


class StateLayout(NamedTuple):
    """Of a packed state (STATE_SIZE): PlatformState's fields, base frame, SI units."""

    position: slice  # (3,) m, of {B}'s origin
    rotation: slice  # (3, 3) row major: the rotation from {B} to {A}
    velocity: slice  # (3,) m/s, of {B}'s origin
    angular_velocity: slice  # (3,) rad/s


class SampleLayout(NamedTuple):
    """Of a packed desired sample (SAMPLE_SIZE): a state and its twist's derivative."""

    position: slice  # (3,) m
    rotation: slice  # (3, 3) row major
    velocity: slice  # (3,) m/s
    angular_velocity: slice  # (3,) rad/s
    acceleration: slice  # (3,) m/s^2
    angular_acceleration: slice  # (3,) rad/s^2


class PointLayout(NamedTuple):
    """Of a packed trajectory point (POINT_SIZE): the time, then the sample's fields."""

    time: int  # s from the trajectory's start
    position: slice
    rotation: slice
    velocity: slice
    angular_velocity: slice
    acceleration: slice
    angular_acceleration: slice


class PlatformLayout(NamedTuple):
    """Of the packed platform constants (PLATFORM_SIZE), from a Platform (dynamics.packed_constants).
    With a payload, ``mass``, ``inertia`` and ``mass_moment`` are those of platform and payload
    together."""

    base_points: slice  # (6, 3) A_i in {A}, m
    platform_points: slice  # (6, 3) B_i in {B}, m
    inertia: slice  # (3, 3) B_I_p, about {B}'s origin, in {B}, kg*m^2
    gravity: slice  # (3,) g in {A}, m/s^2
    mass: int  # m, kg
    cylinder_mass: int  # m_i1, kg
    piston_mass: int  # m_i2, kg
    cylinder_com_distance: int  # c_i1, m from A_i
    piston_com_distance: int  # c_i2, m from B_i
    leg_transverse_inertia: int  # I_xxi, kg*m^2
    mass_moment: slice  # (3,) B_h = m c, first moment of mass about {B}'s origin, in {B}, kg*m
    min_leg_length: int  # m
    max_leg_length: int  # m
    max_force: int  # N, per actuator


class LoadsLayout(NamedTuple):
    """Of the packed loads (LOADS_SIZE): an input of every step, beside the leg forces."""

    base_wrench: slice  # (6,) [f; n] at {B}'s origin, in {A}: N, N*m
    body_wrench: slice  # (6,) [f; n] at {B}'s origin, in {B} (it turns with the platform)
    viscous_friction: int  # b, N*s/m, in each leg's prismatic joint
    coulomb_friction: int  # F_c, N
    coulomb_velocity: int  # v_c, m/s (> 0): F_c tanh(l' / v_c)


class ActuatorLayout(NamedTuple):
    """Of packed actuator parameters (ACTUATOR_SIZE), as ActuatorConfig holds them (pack_actuators)."""

    delay_ns: int  # transport delay of the command, ns (a whole number: round(delay * 1e9))
    time_constant: int  # s, of the first-order force response; 0 = at once
    rate_limit: int  # N/s, fastest change of a leg's force; 0 = none
    min_force: slice  # (6,) N per leg, the least force; -inf = none
    max_force: slice  # (6,) N per leg, the greatest force; +inf = none


class SensorLayout(NamedTuple):
    """Of packed sensor parameters (SENSOR_SIZE), as SensorConfig holds them (pack_sensors); standard
    deviations of Gaussian noise, 0 = none."""

    delay_ns: int  # age of the measurement, ns (a whole number: round(delay * 1e9))
    position_noise: int  # m, per axis
    orientation_noise: int  # rad, per axis of the small rotation exp([n]x) R
    velocity_noise: int  # m/s, per axis
    angular_velocity_noise: int  # rad/s, per axis
    length_bias: slice  # (6,) m per leg, added to the measured lengths
    length_noise: int  # m
    length_quantum: int  # m, resolution of the measured lengths; 0 = none
    rate_noise: int  # m/s


class ControlLayout(NamedTuple):
    """Of a closed-loop run's packed timing and gains (CONTROL_SIZE)."""

    control_period_ns: int  # ns between commands, each held over its period (a whole number)
    physics_step_ns: int  # ns, the integrator's step (a whole number; the last of a period shortened)
    kp: int  # 1/s^2, proportional gain of the computed-torque law (kp = kd = 0: feed-forward)
    kd: int  # 1/s, derivative gain
    reject_beyond_limit: int  # 1: a command beyond max_force is refused (the last one holds); 0: clamped


STATE, STATE_SIZE = _laid_out(StateLayout, position=3, rotation=9, velocity=3, angular_velocity=3)
SAMPLE, SAMPLE_SIZE = _laid_out(
    SampleLayout, position=3, rotation=9, velocity=3, angular_velocity=3, acceleration=3, angular_acceleration=3
)
POINT, POINT_SIZE = _laid_out(
    PointLayout, time=1, position=3, rotation=9, velocity=3, angular_velocity=3, acceleration=3, angular_acceleration=3
)
PLATFORM, PLATFORM_SIZE = _laid_out(
    PlatformLayout,
    base_points=18,
    platform_points=18,
    inertia=9,
    gravity=3,
    mass=1,
    cylinder_mass=1,
    piston_mass=1,
    cylinder_com_distance=1,
    piston_com_distance=1,
    leg_transverse_inertia=1,
    mass_moment=3,
    min_leg_length=1,
    max_leg_length=1,
    max_force=1,
)
LOADS, LOADS_SIZE = _laid_out(
    LoadsLayout, base_wrench=6, body_wrench=6, viscous_friction=1, coulomb_friction=1, coulomb_velocity=1
)
ACTUATOR, ACTUATOR_SIZE = _laid_out(ActuatorLayout, delay_ns=1, time_constant=1, rate_limit=1, min_force=6, max_force=6)
SENSOR, SENSOR_SIZE = _laid_out(
    SensorLayout,
    delay_ns=1,
    position_noise=1,
    orientation_noise=1,
    velocity_noise=1,
    angular_velocity_noise=1,
    length_bias=6,
    length_noise=1,
    length_quantum=1,
    rate_noise=1,
)
CONTROL, CONTROL_SIZE = _laid_out(
    ControlLayout, control_period_ns=1, physics_step_ns=1, kp=1, kd=1, reject_beyond_limit=1
)

# The fields that are matrices, by name (all others are vectors or scalars).
SHAPES = {"rotation": (3, 3), "inertia": (3, 3), "base_points": (6, 3), "platform_points": (6, 3)}


def shape(layout: Any, name: str) -> tuple[int, ...]:
    """The shape of a field: () for a scalar, (n,) for a vector, or the matrix's (SHAPES)."""
    index = getattr(layout, name)
    if isinstance(index, int):
        return ()
    return SHAPES.get(name, (index.stop - index.start,))


@functools.lru_cache(maxsize=None)
def _indices_and_shapes(layout: Any) -> tuple[tuple[int | slice, tuple[int, ...]], ...]:
    return tuple((getattr(layout, name), shape(layout, name)) for name in layout._fields)


def field(array: np.ndarray, layout: Any, name: str) -> np.ndarray:
    """A view of one field of packed arrays (..., SIZE), in its shape (a scalar field: shape (...))."""
    array = np.asarray(array)
    return array[..., getattr(layout, name)].reshape(array.shape[:-1] + shape(layout, name))


def fields(array: np.ndarray, layout: Any) -> tuple[np.ndarray, ...]:
    """Views of every field of packed arrays (..., SIZE), in the layout's order and shapes: e.g.
    ``PlatformState(*fields(states, STATE))``."""
    array = np.asarray(array)
    lead = array.shape[:-1]
    return tuple(array[..., index].reshape(lead + field_shape) for index, field_shape in _indices_and_shapes(layout))


def pack_fields(out: np.ndarray, layout: Any, values) -> np.ndarray:
    """out (..., SIZE) <- every field of the layout from ``values``, an object with attributes of the
    fields' names in their shapes (e.g. a TrajectorySample for SAMPLE, a PlatformState for STATE);
    returns out."""
    lead = out.shape[:-1]
    for name, (index, field_shape) in zip(layout._fields, _indices_and_shapes(layout)):
        value = getattr(values, name)
        out[..., index] = np.reshape(value, lead + (-1,)) if field_shape else value
    return out


def pack_loads(
    base_wrench=None,
    body_wrench=None,
    viscous_friction: float = 0.0,
    coulomb_friction: float = 0.0,
    coulomb_velocity: float = 1e-3,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """The loads (LOADS_SIZE,) as the kernels take them: an external wrench [fx, fy, fz, nx, ny, nz] (N,
    N*m) at {B}'s origin, ``base_wrench`` given in {A} and ``body_wrench`` in {B} (None: zero), and
    friction b l' + F_c tanh(l' / v_c) in every leg's prismatic joint (b in N*s/m, F_c in N, v_c in
    m/s > 0). Written into ``out`` when given (e.g. a simulation's own, in place)."""
    if not coulomb_velocity > 0:
        raise ValueError(f"coulomb_velocity must be positive, got {coulomb_velocity!r}")
    out = np.zeros(LOADS_SIZE) if out is None else out
    out[LOADS.base_wrench] = 0.0 if base_wrench is None else np.asarray(base_wrench, dtype=float)
    out[LOADS.body_wrench] = 0.0 if body_wrench is None else np.asarray(body_wrench, dtype=float)
    out[LOADS.viscous_friction] = viscous_friction
    out[LOADS.coulomb_friction] = coulomb_friction
    out[LOADS.coulomb_velocity] = coulomb_velocity
    return out


def no_loads() -> np.ndarray:
    """Loads (LOADS_SIZE,) of none: no wrench, no friction (a new array: the caller may write it)."""
    return pack_loads()
