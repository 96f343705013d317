"""The simulator without its transport: the Simulation, the in-process controller's loop and the driver
that paces them, what a live change swaps in, and what the simulator reports of its loop. The node
(stewart_ros/ros/simulator_node.py) converts messages, keeps time and calls this; nothing here imports
ROS.

Every access to the simulation and the controller holds ``lock`` (the driver's: the host's callbacks
and the realtime thread share them).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from stewart_ros.model.layout import SAMPLE
from stewart_ros.model.platform import Platform
from stewart_ros.model.state import PlatformState
from stewart_ros.sim.closed_loop import ClosedLoop
from stewart_ros.sim.controller import Controller
from stewart_ros.sim.driver import Driver, Pacing
from stewart_ros.sim.simulation import Simulation, SimulationConfig


class StepTimes:
    """Where a node's per-step time goes, inside its callbacks: seconds per phase summed since the last
    report (time.perf_counter: ~0.1 us a reading). What a profile of the loop needs beside the
    process's CPU time, whose remainder is the executor's and the middleware's take."""

    def __init__(self, *phases: str):
        self.phases = phases
        self.totals = dict.fromkeys(phases, 0.0)
        self.steps = 0

    def add(self, phase: str, seconds: float) -> None:
        self.totals[phase] += seconds

    def report(self) -> dict[str, str]:
        """step_us_<phase>: mean microseconds per step since the last report; then starts anew."""
        steps, totals = self.steps, self.totals
        self.totals, self.steps = dict.fromkeys(self.phases, 0.0), 0
        return {f"step_us_{phase}": f"{totals[phase] / steps * 1e6:.1f}" if steps else "none" for phase in self.phases}


class Snapshot(NamedTuple):
    """One instant of the simulation: stamp (ns of simulation time), packed state (layout.STATE:
    position m, rotation, velocity m/s and angular velocity rad/s, all in the base frame), the applied
    leg forces (6,) N, and which legs are at a stroke limit (6,) bool."""

    stamp_ns: int
    state: np.ndarray
    forces: np.ndarray
    at_limit: np.ndarray


class SimulatorCore:
    """The simulated platform under ``controller`` (in this process, every ``control_ns``) or under the
    commands handed to ``driver.command``, paced ``realtime`` or in lockstep (stewart_ros.sim.driver)."""

    def __init__(
        self,
        platform: Platform,
        config: SimulationConfig,
        initial: PlatformState,
        controller: Controller | None,
        *,
        realtime: bool,
        control_ns: int,
        physics_step_ns: int,
        resend_period: float,
        wait_for_motion: bool,
        pacing: Pacing,
        log: Callable[[str, str], None],
    ):
        self.simulation = Simulation(platform, config, initial, log=log)
        self.controller = controller
        self.loop = ClosedLoop(self.simulation, controller, control_ns) if controller is not None else None
        self.step_times = StepTimes("decode", "compute", "encode", "publish")
        self.driver = Driver(
            self.simulation,
            realtime=realtime,
            control_ns=control_ns,
            physics_step_ns=physics_step_ns,
            loop=self.loop,
            resend_period=resend_period,
            wait_for_motion=wait_for_motion,
            pacing=pacing,
            timer=self.step_times,
        )
        self.lock = self.driver.lock
        self._recent = {"rejected": 0, "clamped": 0}  # commands over the current diagnostics period
        self._rtf_window = (time.monotonic(), 0)  # (wall s, simulated ns) at its start
        self.measured_rtf = 0.0
        self._step_report = self.step_times.report()

    def reconfigure(self, config: SimulationConfig, pacing: Pacing, platform: Platform | None = None) -> None:
        """Swap in a live change whole (lock held by the caller): the simulation's config, the pacing
        and, when given, a platform (a new payload) for the plant and the controller alike."""
        self.simulation.config = config
        self.driver.pacing = pacing
        if platform is not None:
            self.simulation.set_platform(platform)
            if self.controller is not None:
                self.controller.set_platform(platform)

    def count(self, outcome: str) -> None:
        """A command "rejected" or "clamped", for this diagnostics period."""
        with self.lock:
            self._recent[outcome] += 1

    def set_wrench(self, wrench: np.ndarray, frame_id: str, frames: dict[str, str]) -> str | None:
        """An external wrench (N, N m at the platform frame's origin) in the frame ``frame_id`` names
        (``frames``: frame id -> "base" or "platform"), from the next step on; the reason it was refused,
        or None. A refused one is counted and the last one stays."""
        with self.lock:
            try:
                if frame_id not in frames:
                    known = " or ".join(repr(f) for f in frames if f)
                    reason = f"frame_id {frame_id!r}: expected {known}"
                    self.simulation.reject_wrench(reason)
                    raise ValueError(reason)
                self.simulation.set_wrench(wrench, frames[frame_id])
            except ValueError as error:
                return f"platform/wrench rejected: {error}"
        return None

    def snapshot(self) -> Snapshot:
        with self.lock:
            simulation = self.simulation
            return Snapshot(
                simulation.time_ns,
                simulation.packed_state.copy(),
                np.array(simulation.applied, dtype=float),
                simulation.at_min | simulation.at_max,
            )

    def desired_pose(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The in-process controller's desired (position m, rotation 3x3) of its last command, base
        frame; None before the first."""
        with self.lock:
            if self.loop is None or self.controller is None or not self.loop.commanded:
                return None
            desired = self.controller.desired
            return desired[SAMPLE.position].copy(), desired[SAMPLE.rotation].reshape(3, 3).copy()

    def status(self, max_jacobian_condition: float, full_period: bool) -> tuple[str, str, dict]:
        """Level, message and values of the loop (msg_docs, the simulator's diagnostics); full_period:
        a reporting period has passed, so the real-time factor and the recent counts are taken over it
        and started anew."""
        now = time.monotonic()
        with self.lock:
            simulation, controller = self.simulation, self.controller
            recent = dict(self._recent)
            if full_period:
                wall0, sim0 = self._rtf_window
                self.measured_rtf = (simulation.time_ns - sim0) * 1e-9 / max(now - wall0, 1e-9)
                self._rtf_window = (now, simulation.time_ns)
                self._recent = {"rejected": 0, "clamped": 0}
                self._step_report = self.step_times.report()
            level, message, values = simulation.status(max_jacobian_condition, recent["rejected"], recent["clamped"])
            if controller is not None:
                values.update(
                    {f"controller_{k}": v for k, v in controller.counts.items()},
                    controller_mode=controller.mode,
                    position_error_mm=f"{controller.errors[0]:.6f}",
                    orientation_error_deg=f"{controller.errors[1]:.6f}",
                )
        return level, message, dict(real_time_factor=f"{self.measured_rtf:.4f}", **values, **self._step_report)
