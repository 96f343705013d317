"""The references the environments track: a random smooth motion within the workspace, drawn from the
episode's generator, or one the user gives; and the packed table of one at every control period.

The random motion (RandomReference) moves each of the six coordinates, the position of {B}'s origin
about home and the rotation vector r of R = exp([r]x), as a sum of SINES sines of random amplitude,
frequency and phase, faded in from home at rest over RAMP s:

    q_d(t) = s(t) sum_k a_dk sin(2 pi f_dk t + phi_dk),   s the quintic 10 u^3 - 15 u^4 + 6 u^5, u = t / RAMP

so it starts at home at rest with zero acceleration, and |q_d| never exceeds the amplitude bound
(sum_k |a_dk| = bound_d). Velocities and accelerations are analytic; the angular ones those of
exp([r]x) (stewart_ros.model.trajectories). Each drawn motion is checked against the stroke limits
and singularities every CHECK_PERIOD s before an episode runs on it.
"""

from __future__ import annotations

import numpy as np

from stewart_ros.model.layout import SAMPLE, SAMPLE_SIZE, pack_fields
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import exp_so3
from stewart_ros.model.trajectories import SampledTrajectory, TrajectorySample, _angular_motion, _sample_points_many
from stewart_ros.sim.controller import Rejected, check_poses

SINES = 3
RAMP = 0.25  # s, the fade-in from home at rest
# The workspace check's grid (s): the motions here move well under a millimetre in it, against
# margins of centimetres to the stroke limits.
CHECK_PERIOD = 0.01
MAX_JACOBIAN_CONDITION = 500.0  # the controller's own limit (ControllerConfig)


class RandomReference:
    """q_d(t) of the module docstring: t (s, any shape) -> TrajectorySample, base frame, SI units."""

    def __init__(self, home_position, amplitudes, frequencies, phases, duration: float):
        self.home_position = np.asarray(home_position, dtype=float)
        self.amplitudes = np.asarray(amplitudes, dtype=float)  # (6, SINES): m for x, y, z; rad for r
        self.frequencies = np.asarray(frequencies, dtype=float)  # (6, SINES) Hz
        self.phases = np.asarray(phases, dtype=float)  # (6, SINES) rad
        self.duration = float(duration)  # s, as simulate takes a motion's length

    def coordinates(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q'') (..., 6) at t: position offsets (m) and rotation vector (rad), and derivatives."""
        t = np.asarray(t, dtype=float)[..., None, None]
        omega = 2 * np.pi * self.frequencies
        angle = omega * t + self.phases
        sine, cosine = np.sin(angle), np.cos(angle)
        g = np.sum(self.amplitudes * sine, axis=-1)
        dg = np.sum(self.amplitudes * omega * cosine, axis=-1)
        ddg = -np.sum(self.amplitudes * omega * omega * sine, axis=-1)
        u = np.clip(t[..., 0] / RAMP, 0.0, 1.0)
        ramping = t[..., 0] < RAMP
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        ds = np.where(ramping, (30 * u**2 - 60 * u**3 + 30 * u**4) / RAMP, 0.0)
        dds = np.where(ramping, (60 * u - 180 * u**2 + 120 * u**3) / RAMP**2, 0.0)
        return s * g, ds * g + s * dg, dds * g + 2 * ds * dg + s * ddg

    def __call__(self, t) -> TrajectorySample:
        q, dq, ddq = self.coordinates(t)
        r, dr, ddr = q[..., 3:], dq[..., 3:], ddq[..., 3:]
        angular_velocity, angular_acceleration = _angular_motion(r, dr, ddr)
        return TrajectorySample(
            self.home_position + q[..., :3],
            exp_so3(r),
            dq[..., :3],
            angular_velocity,
            ddq[..., :3],
            angular_acceleration,
        )


def random_reference(
    rng: np.random.Generator,
    home_position,
    position_amplitude: float,
    orientation_amplitude: float,
    frequency_range: tuple[float, float],
    duration: float,
) -> RandomReference:
    """A RandomReference drawn from ``rng``: per coordinate SINES amplitudes summing to the bound
    (position_amplitude m for x, y, z; orientation_amplitude rad for the rotation vector), frequencies
    uniform in frequency_range (Hz), phases uniform in [0, 2 pi)."""
    shares = rng.uniform(0.1, 1.0, (6, SINES))
    bounds = np.array([position_amplitude] * 3 + [orientation_amplitude] * 3)
    amplitudes = shares / shares.sum(axis=1, keepdims=True) * bounds[:, None] * rng.choice((-1.0, 1.0), (6, SINES))
    frequencies = rng.uniform(frequency_range[0], frequency_range[1], (6, SINES))
    phases = rng.uniform(0.0, 2 * np.pi, (6, SINES))
    return RandomReference(home_position, amplitudes, frequencies, phases, duration)


def sample_table(reference, control_ns: int, rows: int) -> np.ndarray:
    """(rows, SAMPLE_SIZE): the packed desired sample at t = k * control_ns ns, k = 0 .. rows - 1, as
    the computed-torque controller samples a motion then (a SampledTrajectory by its compiled
    sampler, a RandomReference at all times at once, another callable one time at a time)."""
    times = np.arange(rows) * control_ns * 1e-9
    table = np.empty((rows, SAMPLE_SIZE))
    if isinstance(reference, SampledTrajectory):
        _sample_points_many(reference.points, times, table)
    elif isinstance(reference, RandomReference):
        pack_fields(table, SAMPLE, reference(times))
    else:
        for k, t in enumerate(times.tolist()):
            pack_fields(table[k], SAMPLE, reference(t))
    if not np.all(np.isfinite(table)):
        raise ValueError("reference: its samples are not all finite")
    return table


def check_table(platform: Platform, table: np.ndarray, control_ns: int) -> None:
    """The table's poses within the stroke limits and away from singularities every CHECK_PERIOD s (and
    at its end), or ValueError naming where."""
    step = max(int(round(CHECK_PERIOD / (control_ns * 1e-9))), 1)
    picked = np.unique(np.append(np.arange(0, len(table), step), len(table) - 1))
    positions = table[picked, SAMPLE.position]
    rotations = table[picked, SAMPLE.rotation].reshape(-1, 3, 3)
    try:
        check_poses(
            platform,
            positions,
            rotations,
            MAX_JACOBIAN_CONDITION,
            lambda k: f"reference at t = {picked[k] * control_ns * 1e-9:.3f} s",
        )
    except Rejected as error:
        raise ValueError(str(error)) from None
