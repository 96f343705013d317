"""The simulator's parameters of the simulated plant beyond the paper's ideal mechanism: the actuators
between command and leg, friction in the legs' joints, and the sensors (all off by default), and the
simulation core's configuration of them (stewart_ros.sim.actuators, stewart_ros.sim.sensors)."""

from __future__ import annotations

from stewart_ros.ros.parameters import Param
from stewart_ros.sim.actuators import ActuatorConfig
from stewart_ros.sim.sensors import SensorConfig

PLANT_PARAMETERS = [
    Param("actuator_delay", 0.0, "s, transport delay of the leg force commands (whole physics steps)", at_least=0.0),
    Param("actuator_time_constant", 0.0, "s, first-order response of each leg's force to its command; 0 = at once",
          at_least=0.0),
    Param("actuator_rate_limit", 0.0, "N/s, fastest change of a leg's force; 0 = none", at_least=0.0),
    Param("actuator_min_force", [], "N per leg, the least force each actuator exerts; empty = no limit", length=6),
    Param("actuator_max_force", [], "N per leg, the greatest force each actuator exerts; empty = no limit", length=6),
    Param("joint_viscous_friction", 0.0, "N*s/m, viscous friction b l' in each leg's prismatic joint", at_least=0.0),
    Param("joint_coulomb_friction", 0.0, "N, Coulomb friction F_c tanh(l' / joint_coulomb_velocity) in each leg's "
          "prismatic joint", at_least=0.0),
    Param("joint_coulomb_velocity", 1e-3, "m/s, the leg rate over which the Coulomb friction builds up", minimum=0.0),
    Param("sensor_seed", 0, "seed of the sensors' noise: a lockstep run with one seed is the same run again",
          at_least=0),
    Param("sensor_length_noise", 0.0, "m, standard deviation of the measured leg lengths", at_least=0.0),
    Param("sensor_length_bias", [], "m per leg, added to the measured leg lengths; empty = none", length=6),
    Param("sensor_length_quantum", 0.0, "m, resolution of the measured leg lengths; 0 = none", at_least=0.0),
    Param("sensor_rate_noise", 0.0, "m/s, standard deviation of the measured leg rates", at_least=0.0),
    Param("sensor_position_noise", 0.0, "m, standard deviation per axis of the measured position", at_least=0.0),
    Param("sensor_orientation_noise", 0.0, "rad, standard deviation per axis of the measured orientation's error",
          at_least=0.0),
    Param("sensor_velocity_noise", 0.0, "m/s, standard deviation per axis of the measured velocity", at_least=0.0),
    Param("sensor_angular_velocity_noise", 0.0, "rad/s, standard deviation per axis of the measured angular velocity",
          at_least=0.0),
    Param("sensor_delay", 0.0, "s, age of the measured state when it is published (whole physics steps)", at_least=0.0),
]  # fmt: skip


def _floats(values) -> tuple[float, ...]:
    """Plain floats of a parameter's array (messages then show numbers, not numpy reprs)."""
    return tuple(float(v) for v in values)


def plant_config(p: dict) -> dict:
    """The SimulationConfig fields of these parameters (ValueError for values the cores refuse)."""
    actuators = ActuatorConfig(delay=p["actuator_delay"], time_constant=p["actuator_time_constant"],
                               rate_limit=p["actuator_rate_limit"], min_force=_floats(p["actuator_min_force"]),
                               max_force=_floats(p["actuator_max_force"]))  # fmt: skip
    sensors = SensorConfig(seed=p["sensor_seed"], length_noise=p["sensor_length_noise"],
                           length_bias=_floats(p["sensor_length_bias"]), length_quantum=p["sensor_length_quantum"],
                           rate_noise=p["sensor_rate_noise"], position_noise=p["sensor_position_noise"],
                           orientation_noise=p["sensor_orientation_noise"], velocity_noise=p["sensor_velocity_noise"],
                           angular_velocity_noise=p["sensor_angular_velocity_noise"], delay=p["sensor_delay"])  # fmt: skip
    return dict(actuators=actuators, sensors=sensors, viscous_friction=p["joint_viscous_friction"],
                coulomb_friction=p["joint_coulomb_friction"], coulomb_velocity=p["joint_coulomb_velocity"])
