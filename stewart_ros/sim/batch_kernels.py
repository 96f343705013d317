"""The compiled loops of many runs at once: ``rollout_batch`` (open loop) and ``closed_loop_batch``
(the controller and the simulation), numba ``parallel=True`` over the runs, with nothing per step in
Python. stewart_ros.sim.batch packs their inputs and unpacks their outputs.

Every array is one row per run (b, leading axis), in the layouts of stewart_ros.model.layout:
constants (B, PLATFORM_SIZE), read-only; loads (B, LOADS_SIZE); actuator parameters (B, ACTUATOR_SIZE);
sensor parameters (B, SENSOR_SIZE); states (B, STATE_SIZE). A run's step is the simulator's, by the
same compiled functions Simulation.step calls in the same order (actuator_stages_into,
_physics_step_or_singular, _end_stop_into; the controller's computed_torque_into and the sensors'
measure_into), so run b is its single run bit for bit, whatever the thread count: no run reads
another's numbers, and no arithmetic is reordered (no fastmath).

A run that faults stops there; the others go on. Each run's ``status`` row (STATUS_SIZE) says how it
ended: the rows it recorded, the fault (0 for none, else the simulation's status: FAULT_REASONS), the
simulated time (ns) at the fault, the step or control period it failed in, and how often a leg reached
an end stop.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from stewart_ros.model.control import computed_torque_into
from stewart_ros.model.dynamics import acceleration_into
from stewart_ros.model.jit import njit
from stewart_ros.model.kinematics import legs_into
from stewart_ros.model.layout import CONTROL, PLATFORM, SENSOR, STATE, STATE_SIZE
from stewart_ros.sim.actuators import actuator_stages_into
from stewart_ros.sim.sensors import MEASUREMENT_SIZE, delay_measurement, measure_into
from stewart_ros.sim.simulation import (
    _AT_LIMIT,
    _BEYOND,
    _NONFINITE,
    _OK,
    _check_forces,
    _end_stop_into,
    _physics_step_or_singular,
)

# A run's status row.
ROWS, FAULT, FAULT_TIME_NS, FAILED_AT, CONTACTS = range(5)
STATUS_SIZE = 5
# A delay line fuller than the caller sized it for (a bug of the caller's, never a run's fault).
LINE_FULL = -1


@njit
def _step(
    constants,
    loads,
    method,
    actuator_params,
    actuator_on,
    actuator_state,
    actuator_times,
    actuator_commands,
    actuator_ring,
    command,
    t_ns,
    h_ns,
    x,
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
    status,
):
    """One physics step of h_ns from t_ns under the held ``command``, as Simulation.step: the actuators,
    the integrator, the end stops. x, lengths, rates and at_min, at_max move on in place; a leg newly
    at a limit counts in status[CONTACTS]. Returns _OK or the fault's status (x then unchanged)."""
    if actuator_on:
        if not actuator_stages_into(
            actuator_params,
            actuator_state,
            actuator_times,
            actuator_commands,
            actuator_ring,
            t_ns,
            h_ns,
            command,
            stages,
        ):
            return LINE_FULL
    else:
        for k in range(3):
            stages[k, :] = command
    result = _physics_step_or_singular(
        constants,
        loads,
        method,
        x,
        stages[0],
        stages[1],
        stages[2],
        h_ns * 1e-9,
        stepped,
        stepped_lengths,
        stepped_rates,
    )
    if result == _AT_LIMIT:
        result = _end_stop_into(constants, stepped, x, lengths, rates, new_min, new_max)
        if result != _OK:
            return result
        for i in range(6):
            if (new_min[i] or new_max[i]) and not (at_min[i] or at_max[i]):
                status[CONTACTS] += 1
            at_min[i], at_max[i] = new_min[i], new_max[i]
        return _OK
    if result != _OK:
        return result
    for i in range(6):
        at_min[i] = at_max[i] = False
    x[:] = stepped
    lengths[:] = stepped_lengths
    rates[:] = stepped_rates
    return _OK


@njit
def _clamped(forces, limit, reject, command):
    """Simulation.set_command for finite forces: command <- them, clamped to +-limit, unless they are
    beyond it and ``reject``: then False, and the last command holds."""
    verdict = _check_forces(forces, limit)
    if verdict == _NONFINITE or (verdict == _BEYOND and reject):
        return False
    for i in range(6):
        f = forces[i]
        if f < -limit:  # np.clip's order: max with -limit, then min with +limit
            f = -limit
        if f > limit:
            f = limit
        command[i] = f
    return True


@njit
def _rollout_run(
    b,
    constants,
    loads,
    forces,
    initial,
    methods,
    step_ns,
    actuator_params,
    actuator_on,
    actuator_times,
    actuator_commands,
    every,
    states_out,
    lengths_out,
    status,
):
    """Run b of rollout_batch."""
    x, stepped = initial[b].copy(), np.empty(STATE_SIZE)
    lengths, rates, stepped_lengths, stepped_rates = np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    at_min, at_max = np.zeros(6, dtype=np.bool_), np.zeros(6, dtype=np.bool_)
    new_min, new_max = np.zeros(6, dtype=np.bool_), np.zeros(6, dtype=np.bool_)
    command, stages, actuator_state = np.zeros(6), np.empty((3, 6)), np.zeros(12)
    ring = np.zeros(2, dtype=np.int64)
    legs_into(constants[b], x, lengths, rates)
    run_forces = forces[b if forces.shape[0] > 1 else 0]
    run_loads = loads[b if loads.shape[0] > 1 else 0]
    limit = constants[b, PLATFORM.max_force]
    steps = run_forces.shape[0]
    t_ns = 0
    for k in range(steps + 1):
        if k % every == 0:
            row = k // every
            if states_out.shape[1]:
                states_out[b, row] = x
            if lengths_out.shape[1]:
                lengths_out[b, row] = lengths
            status[b, ROWS] = row + 1
        if k == steps:
            break
        _clamped(run_forces[k], limit, False, command)
        result = _step(
            constants[b],
            run_loads[k if run_loads.shape[0] > 1 else 0],
            methods[b],
            actuator_params[b],
            actuator_on[b],
            actuator_state,
            actuator_times[b],
            actuator_commands[b],
            ring,
            command,
            t_ns,
            step_ns,
            x,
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
        t_ns += step_ns
        if result != _OK:
            status[b, FAULT], status[b, FAULT_TIME_NS], status[b, FAILED_AT] = result, t_ns, k
            return


@njit(parallel=True)
def rollout_batch(
    constants,
    loads,
    forces,
    initial,
    methods,
    step_ns,
    actuator_params,
    actuator_on,
    actuator_times,
    actuator_commands,
    every,
    states_out,
    lengths_out,
    status,
):
    """Open loop: run b from initial[b] under forces[b] (or forces[0]; (T, 6), N, each held over a step of
    step_ns, clamped to max_force) and loads[b] (or the first run's; (1 or T, LOADS_SIZE)), as a Simulation
    stepped by hand with set_command and step. Records every ``every``-th state from step 0 (states_out
    (B, rows, STATE_SIZE) and lengths_out (B, rows, 6); a second axis of 0 records none)."""
    for b in prange(initial.shape[0]):  # prange's index is unsigned, and uint64 with int64 would make a float
        _rollout_run(
            np.int64(b),
            constants,
            loads,
            forces,
            initial,
            methods,
            step_ns,
            actuator_params,
            actuator_on,
            actuator_times,
            actuator_commands,
            every,
            states_out,
            lengths_out,
            status,
        )


@njit
def _command_of(constants, loads, desired, measured, kp, kd, forces):
    """Controller.update's computed torque: whether forces (6) <- finite leg forces (a singular Jacobian
    at the measured state gives none)."""
    error = np.empty(6)
    try:
        if kp > 0 or kd > 0:
            return computed_torque_into(constants, loads, desired, measured, kp, kd, forces, error)
        return computed_torque_into(constants, loads, desired, desired, 0.0, 0.0, forces, error)
    except Exception:  # numba catches no narrower class; the law raises only LinAlgError
        return False


@njit
def _closed_loop_run(
    b,
    constants,
    loads,
    controller_constants,
    controller_loads,
    control,
    methods,
    counts,
    initial,
    actuator_params,
    actuator_on,
    actuator_times,
    actuator_commands,
    sensor_params,
    sensor_on,
    noise,
    sensor_times,
    sensor_values,
    desired,
    desired_index,
    every,
    states_out,
    legs_out,
    forces_out,
    applied_out,
    status,
):
    """Run b of closed_loop_batch: stewart_ros.simulate's loop."""
    x, stepped = initial[b].copy(), np.empty(STATE_SIZE)
    lengths, rates, stepped_lengths, stepped_rates = np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    at_min, at_max = np.zeros(6, dtype=np.bool_), np.zeros(6, dtype=np.bool_)
    new_min, new_max = np.zeros(6, dtype=np.bool_), np.zeros(6, dtype=np.bool_)
    command, forces, answer = np.zeros(6), np.zeros(6), np.empty(6)
    stages, actuator_state, actuator_ring = np.empty((3, 6)), np.zeros(12), np.zeros(2, dtype=np.int64)
    measurement, measured = np.empty(MEASUREMENT_SIZE), np.empty(MEASUREMENT_SIZE)
    sensor_ring = np.zeros(3, dtype=np.int64)
    plant, model = constants[b], controller_constants[b]
    legs_into(plant, x, lengths, rates)
    control_ns, physics_ns = int(control[b, CONTROL.control_period_ns]), int(control[b, CONTROL.physics_step_ns])
    kp, kd, reject = control[b, CONTROL.kp], control[b, CONTROL.kd], control[b, CONTROL.reject_beyond_limit] != 0.0
    limit = plant[PLATFORM.max_force]
    motion = desired[desired_index[b]]
    sensor_delay_ns = int(sensor_params[b, SENSOR.delay_ns])
    t_ns = 0
    count = counts[b]
    for k in range(count):
        recorded = k % every == 0
        row = k // every
        if recorded:
            if states_out.shape[1]:
                states_out[b, row] = x
            if legs_out.shape[1]:
                legs_out[b, row, :6] = lengths
                legs_out[b, row, 6:] = rates
            status[b, ROWS] = row + 1
        if sensor_on[b]:
            measure_into(sensor_params[b], noise[b, k], x, lengths, rates, measurement)
            if not delay_measurement(
                sensor_delay_ns, t_ns, measurement, sensor_times[b], sensor_values[b], sensor_ring, measured
            ):
                status[b, FAULT] = LINE_FULL
                return
            state = measured[:STATE_SIZE]
        else:
            state = x
        if _command_of(model, controller_loads[b], motion[k], state, kp, kd, answer):
            forces[:] = answer
            _clamped(forces, limit, reject, command)
        if recorded:
            if forces_out.shape[1]:
                forces_out[b, row] = forces
            if applied_out.shape[1]:
                applied_out[b, row] = command
        if k == count - 1:
            return
        end = t_ns + control_ns
        while t_ns < end:
            h_ns = min(physics_ns, end - t_ns)
            result = _step(
                plant,
                loads[b],
                methods[b],
                actuator_params[b],
                actuator_on[b],
                actuator_state,
                actuator_times[b],
                actuator_commands[b],
                actuator_ring,
                command,
                t_ns,
                h_ns,
                x,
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
                status[b, FAULT], status[b, FAULT_TIME_NS], status[b, FAILED_AT] = result, t_ns, k
                return


@njit(parallel=True)
def closed_loop_batch(
    constants,
    loads,
    controller_constants,
    controller_loads,
    control,
    methods,
    counts,
    initial,
    actuator_params,
    actuator_on,
    actuator_times,
    actuator_commands,
    sensor_params,
    sensor_on,
    noise,
    sensor_times,
    sensor_values,
    desired,
    desired_index,
    every,
    states_out,
    legs_out,
    forces_out,
    applied_out,
    status,
):
    """Closed loop: run b for counts[b] control periods from initial[b], the computed-torque controller
    (its model controller_constants[b] and known wrench controller_loads[b]; gains, periods and the
    force-limit policy control[b], layout.CONTROL) following desired[desired_index[b]] (the packed
    desired sample at each control period, (count, SAMPLE_SIZE)) on what the sensors measure
    (sensor_params[b] where sensor_on[b], drawing noise[b, k] at period k), the plant constants[b]
    under loads[b] with its actuators (actuator_params[b] where actuator_on[b]). Records every
    ``every``-th period's state, leg lengths and rates (legs_out (B, rows, 12)), commanded forces and the
    command held (after the clamp), as stewart_ros.simulate's rows."""
    for b in prange(initial.shape[0]):
        _closed_loop_run(
            np.int64(b),
            constants,
            loads,
            controller_constants,
            controller_loads,
            control,
            methods,
            counts,
            initial,
            actuator_params,
            actuator_on,
            actuator_times,
            actuator_commands,
            sensor_params,
            sensor_on,
            noise,
            sensor_times,
            sensor_values,
            desired,
            desired_index,
            every,
            states_out,
            legs_out,
            forces_out,
            applied_out,
            status,
        )


@njit(parallel=True)
def accelerations_batch(constants, loads, states, applied, rows, out):
    """out[b, j] <- [a; w'] (m/s^2, rad/s^2), eq. (24) at states[b, j] under the leg forces applied[b, j]
    and loads[b], for the first rows[b] rows (acceleration_into, as forward_acceleration computes it)."""
    for b in prange(states.shape[0]):
        M, C, G, J = np.empty((6, 6)), np.empty(6), np.empty(6), np.empty((6, 6))
        for j in range(rows[b]):
            x = states[b, j]
            p, R = x[STATE.position], np.ascontiguousarray(x[STATE.rotation]).reshape((3, 3))
            acceleration_into(
                constants[b],
                loads[b],
                p,
                R,
                x[STATE.velocity],
                x[STATE.angular_velocity],
                applied[b, j],
                M,
                C,
                G,
                J,
                out[b, j],
            )
