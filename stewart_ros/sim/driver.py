"""The one loop of the simulator: how a Simulation is paced and how it takes its commands.

Two pacings, each with its held-command semantics:

* **realtime**: a thread steps the simulation against the wall clock (``real_time_factor``
  simulated seconds per wall second). A command is held until a newer one comes, and expires after
  the simulation's ``command_timeout`` of simulated time. Only the newest command matters.
* **lockstep**: simulated time advances only as commands come. An external controller's command
  advances one control period and is answered with the state at its end; while none comes the state
  is re-sent every ``resend_period`` s of wall time. With the controller in this process (a
  ClosedLoop) the loop steps as fast as it goes, in batches of ``BATCH_S`` of wall time from a timer
  of the host, so that between batches the host serves its other callbacks.

``stewart_ros.simulate`` runs the same in-process loop offline (``Driver.run``): no host, no pacing.

The driver asks its host (the simulator node; a test) for timers and for publishing the state; it
does no ROS itself. Every access to the simulation, the controller and the driver's own state holds
``lock`` (the host's callbacks and the realtime thread share them).
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from stewart_ros.sim.closed_loop import ClosedLoop
from stewart_ros.sim.simulation import CommandRejected, Simulation

# s of wall time a lockstep batch of in-process control steps runs before the host's other work. Each
# batch costs the host a turn of its executor, which looks at every timer, subscription and event
# handler (rclpy: ~0.2 ms for the simulator's ~70): at 5 ms that was a tenth of a step's CPU.
BATCH_S = 0.02
# s of wall time between looks, while the in-process lockstep waits, whether it can go on.
RESUME_CHECK_S = 0.01
# s behind the wall clock beyond which the realtime loop drops its debt instead of racing to catch up.
MAX_LAG_S = 0.05
# s: Python's switch interval while the realtime thread runs (the default 5 ms lets a busy host
# thread, a flood of commands, hold the interpreter for whole steps).
SWITCH_INTERVAL_S = 1e-4


class Timer(Protocol):
    """A periodic callback of the host (rclpy's Timer has this shape)."""

    def cancel(self) -> None: ...

    def reset(self) -> None: ...

    def is_canceled(self) -> bool: ...


class Host(Protocol):
    """What a driver needs from the process that runs it."""

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Timer: ...

    def publish_state(self) -> bool:
        """Publish the simulation's state now; False once the transport is gone (the loop then ends)."""
        ...

    def publish_command(self, t_ns: int) -> None:
        """The in-process controller's command of the period that starts at t_ns (lock held)."""
        ...

    def sim_time_controller(self) -> bool:
        """Whether a controller that listens to the simulation's clock is present."""
        ...


@dataclass
class Pacing:
    """What can change while the loop runs (the host swaps in a new one)."""

    real_time_factor: float = 1.0  # simulated s per wall s (realtime)
    publish_rate: float = 1000.0  # Hz of simulated time: states published (realtime)


@dataclass(frozen=True)
class CommandOutcome:
    """What became of a command: clamped to max_force, refused (the reason), and whether the state
    is due now (lockstep: the end of the period it advanced)."""

    clamped: bool = False
    rejected: str | None = None
    publish: bool = False


class StepTimer(Protocol):
    """Where the loop's CPU per step is counted (the node's diagnostics)."""

    steps: int

    def add(self, name: str, seconds: float) -> None: ...


class Driver:
    """Paces ``simulation`` (``realtime`` or lockstep), driven by ``loop`` (a controller in this
    process) or by commands handed to ``command``. ``control_ns``: the simulated time a lockstep
    command or an in-process control period advances; ``physics_step_ns``: a realtime step under an
    external controller."""

    def __init__(
        self,
        simulation: Simulation,
        *,
        realtime: bool,
        control_ns: int,
        physics_step_ns: int,
        loop: ClosedLoop | None = None,
        resend_period: float = 0.2,
        wait_for_motion: bool = False,
        pacing: Pacing | None = None,
        timer: StepTimer | None = None,
    ):
        self.simulation, self.loop = simulation, loop
        self.realtime = realtime
        self.control_ns, self.physics_step_ns = int(control_ns), int(physics_step_ns)
        self.resend_period, self.wait_for_motion = resend_period, wait_for_motion
        self.pacing = pacing or Pacing()
        self.timer = timer
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._switch_interval: float | None = None
        self._host: Host | None = None
        self._batch: Timer | None = None
        self._resume_timer: Timer | None = None  # runs only while the batches wait
        self._last_sent = time.monotonic()  # wall time of the last command taken or state re-sent

    # -- what the host sets up ------------------------------------------------------------------

    @property
    def newest_command_only(self) -> bool:
        """Whether only the newest command matters (realtime) or every one advances the loop (lockstep)."""
        return self.realtime

    @property
    def executor(self) -> str:
        """The executor that serves this loop best: rclpy's EventsExecutor costs several times less
        per callback, but with a timer that is always due (the in-process lockstep batches) it runs
        no other timer for seconds; the SingleThreadedExecutor takes turns."""
        return "single" if self.loop is not None and not self.realtime else "events"

    def start(self, host: Host) -> None:
        """Start the loop: the realtime thread, or the host's timers of a lockstep loop."""
        self._host = host
        if self.realtime:
            self._switch_interval = sys.getswitchinterval()
            sys.setswitchinterval(SWITCH_INTERVAL_S)
            self._thread = threading.Thread(target=self._run_realtime, name="physics", daemon=True)
            self._thread.start()
        elif self.loop is not None:
            host.publish_state()
            self._batch = host.create_timer(0.0, self._run_batch)
            self._resume_timer = host.create_timer(RESUME_CHECK_S, self._resume)
            self._resume_timer.cancel()
        else:
            host.create_timer(self.resend_period, self._resend)
            host.publish_state()

    def stop(self) -> None:
        """End the loop (the realtime thread joined) and give the interpreter its switch interval back."""
        self._stop.set()
        thread = self._thread
        if thread is not None and thread.is_alive() and thread is not threading.current_thread():
            thread.join(1.0)
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None

    # -- commands of an external controller ------------------------------------------------------

    def command(self, forces: np.ndarray, decode_s: float = 0.0) -> CommandOutcome:
        """Six leg forces (N) from an external controller: held from now on; in lockstep, the
        simulation advances one control period under them and the state at its end is due.
        ``decode_s``: the host's CPU time to decode them, counted with the step's."""
        started = time.perf_counter()
        with self.lock:
            try:
                clamped = self.simulation.set_command(forces)
            except CommandRejected as error:
                reason = f"leg_forces rejected: {error}"
                outcome = CommandOutcome(rejected=reason)
                self.simulation.last_rejection = reason
            else:
                outcome = CommandOutcome(clamped=clamped, publish=not self.realtime)
                self._last_sent = time.monotonic()
                if not self.realtime:
                    self.simulation.advance(self.control_ns)
            if self.timer is not None:
                self.timer.add("decode", decode_s)
                self.timer.add("compute", time.perf_counter() - started)
                self.timer.steps += 1
        return outcome

    def reject(self, reason: str) -> None:
        """Count a command refused before it reached the simulation (undecodable bytes)."""
        with self.lock:
            self.simulation.reject(reason)

    def reset(self) -> bool:
        """Back to the initial state at rest; whether the host should publish the state now (an
        external lockstep controller waits for it)."""
        with self.lock:
            self.simulation.reset()
        return not self.realtime and self.loop is None

    # -- the loops -------------------------------------------------------------------------------

    def run(self, periods: int, observe: Callable[[int], None]) -> int:
        """The in-process loop with no host and no pacing (``stewart_ros.simulate``): ``periods``
        control periods as fast as they go. In period k the controller commands for the state at
        k * control_ns, ``observe(k)`` sees the state and the command of that instant, and the
        simulation steps to the next period (except after the last). Stops after the period in which
        a fault occurs; returns the number of periods run."""
        if self.loop is None or self.realtime:
            raise ValueError("run() drives an in-process controller in lockstep")
        for k in range(periods):
            with self.lock:
                self._control_step(observe=lambda: observe(k), advance=k < periods - 1)
                if self.simulation.fault is not None:
                    return k + 1
        return periods

    def _control_step(self, observe: Callable[[], None] | None = None, advance: bool = True) -> None:
        """One control period of the in-process loop: command, publish it, advance; lock held."""
        loop = self.loop
        assert loop is not None
        t_ns = self.simulation.time_ns
        started = time.perf_counter()
        loop.command()
        if observe is not None:
            observe()
        if advance:
            self.simulation.advance(self.control_ns)
        if self.timer is not None:
            self.timer.add("compute", time.perf_counter() - started)
            self.timer.steps += 1
        if loop.commanded and self._host is not None:
            self._host.publish_command(t_ns)

    def _run_realtime(self) -> None:
        host = self._host
        assert host is not None
        deadline = time.monotonic()
        steps = 0
        while not self._stop.is_set():
            # Read each step: the pacing may change at run time.
            step_ns = self.control_ns if self.loop is not None else self.physics_step_ns
            pacing = self.pacing
            period = step_ns * 1e-9 / pacing.real_time_factor
            publish_every = max(1, round(1.0 / (pacing.publish_rate * step_ns * 1e-9)))
            deadline += period
            delay = deadline - time.monotonic()
            if delay > 0.01:
                self._stop.wait(delay)
            elif delay > 0:
                # Wakes ~15 us of CPU cheaper than Event.wait, 1000 times a second; stop() is
                # still seen within the step.
                time.sleep(delay)
            elif delay < -MAX_LAG_S:
                deadline = time.monotonic()
            with self.lock:
                if self.loop is not None:
                    self._control_step()
                else:
                    self.simulation.step(step_ns)
            steps += 1
            if steps % publish_every == 0 and not host.publish_state():
                return

    def _ready(self) -> bool:
        """Whether the in-process lockstep can step: a motion to follow (when it waits for one) and no fault."""
        loop = self.loop
        assert loop is not None
        waiting = self.wait_for_motion and not getattr(loop.controller, "has_motion", True)
        return not waiting and self.simulation.fault is None

    def _run_batch(self) -> None:
        """The in-process lockstep: steps as fast as they go, every state published, for BATCH_S of
        wall time; then the host's other work, then the next batch."""
        host, batch = self._host, self._batch
        assert host is not None and batch is not None
        end = time.monotonic() + BATCH_S
        while not self._stop.is_set():
            with self.lock:
                ready = self._ready()
                if ready:
                    self._control_step()
            if not ready:  # waiting for the first motion, or stopped on a fault until a reset
                batch.cancel()
                self._last_sent = 0.0  # re-send the state at once
                assert self._resume_timer is not None
                self._resume_timer.reset()
                return
            if not host.publish_state() or time.monotonic() > end:
                return

    def _resume(self) -> None:
        """While the batches wait: go on once ready, and meanwhile re-send the state every
        resend_period (a subscriber that joins now still sees where the platform is)."""
        host, batch, resume = self._host, self._batch, self._resume_timer
        assert host is not None and batch is not None and resume is not None
        if not batch.is_canceled():
            resume.cancel()
            return
        with self.lock:
            ready = self._ready()
        if ready:
            resume.cancel()
            batch.reset()
        elif time.monotonic() - self._last_sent >= self.resend_period:
            self._last_sent = time.monotonic()
            host.publish_state()

    def _resend(self) -> None:
        """While no command comes: re-send the state. Before the first command, with the platform held
        and a controller present that listens to the clock, also advance one control period: a
        controller driven by a timer on simulation time has its first tick one period after its
        clock's start, and would otherwise wait for a clock message that never comes."""
        host = self._host
        assert host is not None
        if time.monotonic() - self._last_sent < self.resend_period:
            return
        with self.lock:
            waiting = self.simulation.holding and self.simulation.command_time_ns is None
        if waiting and host.sim_time_controller():
            with self.lock:
                self.simulation.advance(self.control_ns)
        self._last_sent = time.monotonic()
        host.publish_state()
