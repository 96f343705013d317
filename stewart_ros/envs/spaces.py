"""The observation and action spaces of the stewart_ros environments, element by element.

The observation (OBSERVATION, 36 numbers, base frame {A}, SI units) is what the sensors measure of the
platform, against the reference at the observation's time t, and the reference's motion for the
command that answers it:

====  ========================  ========  ==========================================================
 #    name                      unit      meaning
====  ========================  ========  ==========================================================
0-2   position_error            m         p_d(t) - p(t), of {B}'s origin
3-5   orientation_error         rad       log(R_d(t) R(t)^T) as a rotation vector (base frame)
6-8   velocity                  m/s       v(t), of {B}'s origin
9-11  angular_velocity          rad/s     w(t)
12-17 leg_lengths               m         l_1 .. l_6 (the length sensors' reading)
18-23 leg_rates                 m/s       l'_1 .. l'_6
24-26 reference_velocity        m/s       v_d(t), for the coming step
27-29 reference_angular_velocity rad/s    w_d(t)
30-32 reference_acceleration    m/s^2     v'_d(t)
33-35 reference_angular_acceleration rad/s^2  w'_d(t)
====  ========================  ========  ==========================================================

The action is six leg forces (N, + = extension), bounded by the platform's max_force: in
``action="force"`` the forces themselves in [-max_force, max_force], in ``action="normalized"`` a
number in [-1, 1] per leg, times max_force. With ``residual=True`` the action adds to the
computed-torque controller's forces. Whatever the action, the sum is clamped to +-max_force as the
simulator clamps a command.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from stewart_ros.sim.env_kernels import OBSERVATION, OBSERVATION_SIZE

ACTIONS = ("force", "normalized")


# The observation's fields by name (the kernel's layout, which writes them): OBSERVATION.velocity, ...
__all__ = ["ACTIONS", "BOUNDS", "OBSERVATION", "OBSERVATION_SIZE", "UNITS", "action_space", "observation_space"]

# The unit of each field, for the docs and the tables (msg_docs style).
UNITS = {
    "position_error": "m",
    "orientation_error": "rad",
    "velocity": "m/s",
    "angular_velocity": "rad/s",
    "leg_lengths": "m",
    "leg_rates": "m/s",
    "reference_velocity": "m/s",
    "reference_angular_velocity": "rad/s",
    "reference_acceleration": "m/s^2",
    "reference_angular_acceleration": "rad/s^2",
}


# The bound of each field's magnitude. What the mechanism can do: the workspace is well under a metre
# across; a rotation vector's components are within pi; the speeds are the controller's limits for a
# measured state (ControllerConfig.max_state_speed, max_state_angular_speed), which 200 N actuators on
# a 0.15 m stroke stay far below; a leg rate is at most |v| + |w| |b_i|. The reference's are checked
# against them at reset.
BOUNDS = {
    "position_error": 1.0,
    "orientation_error": np.pi,
    "velocity": 100.0,
    "angular_velocity": 1000.0,
    "leg_lengths": 2.0,
    "leg_rates": 400.0,
    "reference_velocity": 100.0,
    "reference_angular_velocity": 1000.0,
    "reference_acceleration": 1e5,
    "reference_angular_acceleration": 1e6,
}


def observation_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the observation (OBSERVATION_SIZE,): +-BOUNDS, the leg lengths in [0, 2] m."""
    high = np.empty(OBSERVATION_SIZE)
    for name in OBSERVATION._fields:
        high[getattr(OBSERVATION, name)] = BOUNDS[name]
    low = -high
    low[OBSERVATION.leg_lengths] = 0.0
    return low, high


def observation_space() -> spaces.Box:
    """The observation's Box (observation_bounds)."""
    low, high = observation_bounds()
    return spaces.Box(low, high, dtype=np.float64)


def action_space(action: str, max_force: float) -> spaces.Box:
    """Six leg forces: N in [-max_force, max_force], or [-1, 1] for ``action="normalized"``."""
    bound = 1.0 if action == "normalized" else float(max_force)
    return spaces.Box(-bound, bound, shape=(6,), dtype=np.float64)
