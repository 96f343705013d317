"""The compiled step of N Gymnasium environments at once (stewart_ros.envs): ``step_envs``, numba
``parallel=True`` over the environments, with nothing per control period in Python.

An environment's step is a frame skip of control periods. Each period is stewart_ros.simulate's: the
command (the policy's forces, plus the computed-torque forces when residual) clamped to max_force
and held over the period, the physics steps of batch_kernels._step (actuators, integrator, end
stops: the Simulation step), then the sensors' measurement of the new state. After the last period
the kernel writes the observation (stewart_ros.envs.spaces.OBSERVATION) and the terms of the reward,
and the computed-torque forces for the state observed, which a residual command adds next.

Every array is one row per environment (b), in the layouts of stewart_ros.model.layout; the rows an
environment keeps between steps (its state, actuator and sensor lines, clock) are written in place.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import prange

from stewart_ros.model.jit import njit
from stewart_ros.model.layout import CONTROL, PLATFORM, SAMPLE, SENSOR, STATE, STATE_SIZE, _laid_out
from stewart_ros.model.rotations import log_so3_into
from stewart_ros.sim.batch_kernels import (
    CONTACTS,
    FAILED_AT,
    FAULT,
    FAULT_TIME_NS,
    LINE_FULL,
    _clamped,
    _command_of,
    _step,
)
from stewart_ros.sim.sensors import MEASUREMENT_SIZE, delay_measurement, measure_into
from stewart_ros.sim.simulation import _OK

# The columns of ``terms``: the reward's inputs at the end of a step, and whether it ends the episode.
POSITION_ERROR, ORIENTATION_ERROR, EFFORT, STOPPED = range(4)
TERMS_SIZE = 4


class ObservationLayout(NamedTuple):
    """Of an observation (OBSERVATION_SIZE), base frame, SI units (stewart_ros.envs.spaces documents it)."""

    position_error: slice  # (3,) m, p_d - p
    orientation_error: slice  # (3,) rad, log(R_d R^T)
    velocity: slice  # (3,) m/s
    angular_velocity: slice  # (3,) rad/s
    leg_lengths: slice  # (6,) m
    leg_rates: slice  # (6,) m/s
    reference_velocity: slice  # (3,) m/s
    reference_angular_velocity: slice  # (3,) rad/s
    reference_acceleration: slice  # (3,) m/s^2
    reference_angular_acceleration: slice  # (3,) rad/s^2


OBSERVATION, OBSERVATION_SIZE = _laid_out(
    ObservationLayout,
    position_error=3,
    orientation_error=3,
    velocity=3,
    angular_velocity=3,
    leg_lengths=6,
    leg_rates=6,
    reference_velocity=3,
    reference_angular_velocity=3,
    reference_acceleration=3,
    reference_angular_acceleration=3,
)
# A measurement (sensors.MEASUREMENT_SIZE): the state, then the leg lengths, then the leg rates.
_LENGTHS, _RATES = STATE_SIZE, STATE_SIZE + 6

# ``periods[b]``: SKIP leaves environment b alone; OBSERVE (a reset one) measures and observes only.
SKIP, OBSERVE = -1, 0


@njit
def _observe(b, measured, desired, row, controller_constants, controller_loads, control, feedback, observation, terms):
    """observation[b] and the tracking terms from the measurement in effect and the desired sample of
    ``row``; feedback[b] <- the computed-torque forces for them (kept as they were when none are finite)."""
    m, sample = measured[b], desired[b, row]
    obs = observation[b]
    p, R = m[STATE.position], np.ascontiguousarray(m[STATE.rotation]).reshape((3, 3))
    R_d = np.ascontiguousarray(sample[SAMPLE.rotation]).reshape((3, 3))
    relative = np.empty((3, 3))
    for a in range(3):
        for c in range(3):
            relative[a, c] = R_d[a, 0] * R[c, 0] + R_d[a, 1] * R[c, 1] + R_d[a, 2] * R[c, 2]
    turn = np.empty(3)
    log_so3_into(relative, turn)
    position_error, orientation_error = 0.0, 0.0
    for a in range(3):
        e = sample[SAMPLE.position.start + a] - p[a]
        obs[OBSERVATION.position_error.start + a] = e
        obs[OBSERVATION.orientation_error.start + a] = turn[a]
        position_error += e * e
        orientation_error += turn[a] * turn[a]
        obs[OBSERVATION.velocity.start + a] = m[STATE.velocity.start + a]
        obs[OBSERVATION.angular_velocity.start + a] = m[STATE.angular_velocity.start + a]
        obs[OBSERVATION.reference_velocity.start + a] = sample[SAMPLE.velocity.start + a]
        obs[OBSERVATION.reference_angular_velocity.start + a] = sample[SAMPLE.angular_velocity.start + a]
        obs[OBSERVATION.reference_acceleration.start + a] = sample[SAMPLE.acceleration.start + a]
        obs[OBSERVATION.reference_angular_acceleration.start + a] = sample[SAMPLE.angular_acceleration.start + a]
    for i in range(6):
        obs[OBSERVATION.leg_lengths.start + i] = m[_LENGTHS + i]
        obs[OBSERVATION.leg_rates.start + i] = m[_RATES + i]
    terms[b, POSITION_ERROR] = np.sqrt(position_error)
    terms[b, ORIENTATION_ERROR] = np.sqrt(orientation_error)
    answer = np.empty(6)
    if _command_of(
        controller_constants[b],
        controller_loads[b],
        sample,
        m[:STATE_SIZE],
        control[b, CONTROL.kp],
        control[b, CONTROL.kd],
        answer,
    ):
        feedback[b] = answer


@njit
def _measure(b, x, legs, sensor_params, sensor_on, noise, j, t_ns, sensor_times, sensor_values, sensor_ring, measured):
    """measured[b] <- the measurement in effect at t_ns of the state x[b] (the state itself without
    sensors), drawing noise[b, j]. False when the sensor's delay line is full (a caller's bug)."""
    if not sensor_on[b]:
        measured[b, :STATE_SIZE] = x[b]
        measured[b, _LENGTHS:] = legs[b]
        return True
    taken = np.empty(MEASUREMENT_SIZE)
    measure_into(sensor_params[b], noise[b, j], x[b], legs[b, :6], legs[b, 6:], taken)
    return delay_measurement(
        int(sensor_params[b, SENSOR.delay_ns]),
        t_ns,
        taken,
        sensor_times[b],
        sensor_values[b],
        sensor_ring[b],
        measured[b],
    )


@njit
def _step_env(
    b,
    constants,
    loads,
    controller_constants,
    controller_loads,
    control,
    methods,
    actuator_params,
    actuator_on,
    actuator_state,
    actuator_times,
    actuator_commands,
    actuator_ring,
    sensor_params,
    sensor_on,
    sensor_times,
    sensor_values,
    sensor_ring,
    x,
    legs,
    limits,
    clock,
    status,
    measured,
    feedback,
    command,
    desired,
    rows,
    forces,
    residual,
    periods,
    noise,
    observation,
    terms,
):
    """Environment b of step_envs."""
    plant = constants[b]
    limit = plant[PLATFORM.max_force]
    control_ns, physics_ns = int(control[b, CONTROL.control_period_ns]), int(control[b, CONTROL.physics_step_ns])
    count = periods[b]
    stepped, stages = np.empty(STATE_SIZE), np.empty((3, 6))
    stepped_lengths, stepped_rates = np.empty(6), np.empty(6)
    lengths, rates = legs[b, :6], legs[b, 6:]
    at_min, at_max = limits[b, :6], limits[b, 6:]
    new_min, new_max = np.zeros(6, dtype=np.bool_), np.zeros(6, dtype=np.bool_)
    contacts = status[b, CONTACTS]
    effort = 0.0
    wanted = np.empty(6)
    for j in range(count):
        if status[b, FAULT] != 0:
            break
        if j > 0 and residual[b]:  # the first period's forces were computed with the observation
            answer = np.empty(6)
            if _command_of(
                controller_constants[b],
                controller_loads[b],
                desired[b, rows[b]],
                measured[b, :STATE_SIZE],
                control[b, CONTROL.kp],
                control[b, CONTROL.kd],
                answer,
            ):
                feedback[b] = answer
        for i in range(6):
            wanted[i] = forces[b, i] + feedback[b, i] if residual[b] else forces[b, i]
        _clamped(wanted, limit, False, command[b])
        for i in range(6):
            effort += (command[b, i] / limit) ** 2 / 6.0
        t_ns = clock[b]
        end = t_ns + control_ns
        while t_ns < end:
            h_ns = min(physics_ns, end - t_ns)
            result = _step(
                plant,
                loads[b],
                methods[b],
                actuator_params[b],
                actuator_on[b],
                actuator_state[b],
                actuator_times[b],
                actuator_commands[b],
                actuator_ring[b],
                command[b],
                t_ns,
                h_ns,
                x[b],
                stepped,
                lengths,
                rates,
                stepped_lengths,
                stepped_rates,
                at_min,
                at_max,
                new_min,
                new_max,
                stages,
                status[b],
            )
            t_ns += h_ns
            if result != _OK:
                status[b, FAULT], status[b, FAULT_TIME_NS], status[b, FAILED_AT] = result, t_ns, rows[b]
                break
        clock[b] = t_ns
        if status[b, FAULT] != 0:
            break
        rows[b] += 1
        if not _measure(
            b, x, legs, sensor_params, sensor_on, noise, j, t_ns, sensor_times, sensor_values, sensor_ring, measured
        ):
            status[b, FAULT] = LINE_FULL
            return
    if count == OBSERVE and not _measure(
        b, x, legs, sensor_params, sensor_on, noise, 0, clock[b], sensor_times, sensor_values, sensor_ring, measured
    ):
        status[b, FAULT] = LINE_FULL
        return
    _observe(
        b, measured, desired, rows[b], controller_constants, controller_loads, control, feedback, observation, terms
    )
    terms[b, EFFORT] = effort / count if count > 0 else 0.0
    at_stop = status[b, CONTACTS] > contacts
    for i in range(6):
        at_stop = at_stop or at_min[i] or at_max[i]
    terms[b, STOPPED] = 1.0 if (at_stop or status[b, FAULT] != 0) else 0.0


@njit(parallel=True)
def step_envs(
    constants,
    loads,
    controller_constants,
    controller_loads,
    control,
    methods,
    actuator_params,
    actuator_on,
    actuator_state,
    actuator_times,
    actuator_commands,
    actuator_ring,
    sensor_params,
    sensor_on,
    sensor_times,
    sensor_values,
    sensor_ring,
    x,
    legs,
    limits,
    clock,
    status,
    measured,
    feedback,
    command,
    desired,
    rows,
    forces,
    residual,
    periods,
    noise,
    observation,
    terms,
):
    """Step environment b by periods[b] control periods under forces[b] (N, held; plus feedback[b], the
    computed-torque forces, where residual[b]), or only measure and observe it (periods[b] == OBSERVE,
    after a reset), or leave it (SKIP).

    Parameters, one row per environment: constants (read-only) and loads of the plant; the controller's
    model and known wrench; control (layout.CONTROL: periods, gains); methods (the integrator);
    actuator_* and sensor_* as batch_kernels.closed_loop_batch takes them, with their rings per row.
    State, written in place: x (layout.STATE), legs (lengths then rates, 12), limits (at_min then
    at_max, 12 bools), clock (ns), status (batch_kernels' status row), measured (the measurement in
    effect, MEASUREMENT_SIZE), feedback (6), command (the forces held, 6), rows (the desired sample's
    index, one per control period). desired (N, rows, layout.SAMPLE) is the reference at every
    control period; noise (N, periods, draws) the sensors' standard normal numbers, one row per
    measurement. Out: observation (N, OBSERVATION_SIZE) and terms (N, TERMS_SIZE)."""
    for b in prange(x.shape[0]):
        if periods[b] != SKIP:
            _step_env(
                np.int64(b),
                constants,
                loads,
                controller_constants,
                controller_loads,
                control,
                methods,
                actuator_params,
                actuator_on,
                actuator_state,
                actuator_times,
                actuator_commands,
                actuator_ring,
                sensor_params,
                sensor_on,
                sensor_times,
                sensor_values,
                sensor_ring,
                x,
                legs,
                limits,
                clock,
                status,
                measured,
                feedback,
                command,
                desired,
                rows,
                forces,
                residual,
                periods,
                noise,
                observation,
                terms,
            )


@njit
def step_envs_serial(
    constants,
    loads,
    controller_constants,
    controller_loads,
    control,
    methods,
    actuator_params,
    actuator_on,
    actuator_state,
    actuator_times,
    actuator_commands,
    actuator_ring,
    sensor_params,
    sensor_on,
    sensor_times,
    sensor_values,
    sensor_ring,
    x,
    legs,
    limits,
    clock,
    status,
    measured,
    feedback,
    command,
    desired,
    rows,
    forces,
    residual,
    periods,
    noise,
    observation,
    terms,
):
    """step_envs on the calling thread: the same numbers. A step of a few hundred environments is a few
    ms of work, which a parallel region's start costs as much as on a loaded machine (its threads wait
    for a core)."""
    for b in range(x.shape[0]):
        if periods[b] != SKIP:
            _step_env(
                np.int64(b),
                constants,
                loads,
                controller_constants,
                controller_loads,
                control,
                methods,
                actuator_params,
                actuator_on,
                actuator_state,
                actuator_times,
                actuator_commands,
                actuator_ring,
                sensor_params,
                sensor_on,
                sensor_times,
                sensor_values,
                sensor_ring,
                x,
                legs,
                limits,
                clock,
                status,
                measured,
                feedback,
                command,
                desired,
                rows,
                forces,
                residual,
                periods,
                noise,
                observation,
                terms,
            )
