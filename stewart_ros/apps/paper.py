"""The paper's experiments (Jing & Li 2022, Sections III and IV), computed with the model.

* Section III: the 5 mm, 1 Hz sinusoid along z (eq. 23): leg lengths (Fig. 7) and inverse-dynamics
  leg forces (Fig. 11).
* Section IV: the rise-and-turn example (eqs. 27-28): leg forces by inverse dynamics (eq. 22), then
  those forces integrated forward (eq. 24) with the paper's Euler scheme (eqs. 25-26) and with RK4,
  and the errors against the given trajectory (Figs. 14-17).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from stewart_ros.apps.progress import quiet
from stewart_ros.model.dynamics import inverse_dynamics
from stewart_ros.model.integrators import Solution, integrate
from stewart_ros.model.kinematics import leg_lengths
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import matrix_to_axis_angle, rotation_angle_between
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import PaperSectionIV, PaperSinusoid, TrajectorySample


@dataclass
class ForwardRun:
    method: str
    dt: float
    solution: Solution
    position_error: np.ndarray  # (N,) m, |p - p_desired|
    orientation_error: np.ndarray  # (N,) rad, angle of R_desired^T R


@dataclass
class PaperResults:
    times: np.ndarray  # (N,) s, the output samples of both sections
    section3: TrajectorySample
    section3_lengths: np.ndarray  # (N, 6) m
    section3_forces: np.ndarray  # (N, 6) N
    section4: TrajectorySample
    section4_lengths: np.ndarray
    section4_forces: np.ndarray
    forward_runs: list[ForwardRun]


def forward_round_trip(platform: Platform, trajectory, times: np.ndarray, method: str, dt: float) -> ForwardRun:
    """Integrate the inverse-dynamics forces of a trajectory (evaluated exactly at every stage time)
    from its initial state, and compare with the trajectory itself."""
    forces = lambda t: inverse_dynamics(platform, *trajectory(t))  # noqa: E731
    start = trajectory(times[0])
    initial = PlatformState(start.position, start.rotation, start.velocity, start.angular_velocity)
    solution = integrate(platform, initial, forces, times, dt=dt, method=method)
    desired = trajectory(times)
    return ForwardRun(
        method,
        dt,
        solution,
        np.linalg.norm(solution.position - desired.position, axis=-1),
        rotation_angle_between(desired.rotation, solution.rotation),
    )


def run_paper(platform: Platform, sample_period: float = 1e-3, dt: float = 1e-3, say: Callable = quiet) -> PaperResults:
    """Both sections on one time grid; say(line) reports each stage."""
    times = np.round(np.arange(0.0, 1.0 + sample_period / 2, sample_period), 12)
    sinusoid, example = PaperSinusoid(platform.home_position), PaperSectionIV(platform.home_position)
    s3, s4 = sinusoid(times), example(times)
    s3_lengths, s3_forces = leg_lengths(platform, s3.position, s3.rotation), inverse_dynamics(platform, *s3)
    s4_lengths, s4_forces = leg_lengths(platform, s4.position, s4.rotation), inverse_dynamics(platform, *s4)
    say(f"Sections III and IV: leg lengths and inverse dynamics at {times.size} samples")
    runs = []
    for method in ("paper-euler", "rk4"):
        runs.append(forward_round_trip(platform, example, times, method, dt))
        say(f"Section IV forward run: {method}, dt = {dt * 1e3:g} ms, {times[-1]:g} s")
    return PaperResults(times, s3, s3_lengths, s3_forces, s4, s4_lengths, s4_forces, runs)


def summary_table(results: PaperResults) -> str:
    """The figures of the reproduction as a plain-text table."""
    lines = []
    add = lines.append
    r = results
    add("Section III: z = z0 + 5 mm sin(2 pi t), 1 s (paper Figs. 7 and 11)")
    add(
        f"  leg length        {r.section3_lengths.min() * 1e3:9.4f} .. {r.section3_lengths.max() * 1e3:9.4f} mm"
        f"  (all six legs equal to {np.ptp(r.section3_lengths, axis=1).max():.1e} m)"
    )
    add(f"  leg force         {r.section3_forces.min():9.4f} .. {r.section3_forces.max():9.4f} N")
    add("Section IV: z + 30 mm and 10 deg about x in 1 s (eqs. 27-28)")
    add("  leg   force min (N)  force max (N)  length min (mm)  length max (mm)")
    for leg in range(6):
        f, l = r.section4_forces[:, leg], r.section4_lengths[:, leg] * 1e3
        add(f"  {leg + 1:3d}   {f.min():13.4f}  {f.max():13.4f}  {l.min():15.4f}  {l.max():15.4f}")
    add("Forward dynamics of those forces from the initial state, errors against the given motion")
    add("  integrator     dt (ms)   max position error (mm)   max orientation error (deg)   final z error (mm)")
    for run in r.forward_runs:
        z_error = (run.solution.position[-1, 2] - r.section4.position[-1, 2]) * 1e3
        add(
            f"  {run.method:13s} {run.dt * 1e3:7.3f}   {run.position_error.max() * 1e3:23.3e}"
            f"   {np.degrees(run.orientation_error.max()):27.3e}   {z_error:17.3e}"
        )
    return "\n".join(lines)


def rotation_about_x(rotation: np.ndarray) -> np.ndarray:
    """Signed rotation angle about x (rad) of rotations that are (close to) rotations about x."""
    axis, angle = matrix_to_axis_angle(rotation)
    return angle * np.sign(axis[..., 0] + (axis[..., 0] == 0))
