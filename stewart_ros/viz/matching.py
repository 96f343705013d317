"""Matching the leg force commands, which carry no stamp, to the states that show them applied, so
that a viewer can place them on the simulation timeline."""

from __future__ import annotations

import collections

import numpy as np


class CommandPlacer:
    """Puts leg force commands, which carry no stamp, on the simulation timeline.

    A command's time is that of the state it answers, but it arrives interleaved with the states of
    other publishers in no fixed order, and on a busy viewer several states late. The simulator
    reports, with each joint state, the force it applied over the step that ends at that stamp
    (effort, after clamping to max_force). So a command is placed where it shows up as applied: at
    the start of the first step whose effort equals it (clamped; exactly, as the bytes are the
    command's). A step is taken to be the smallest interval seen between two joint states (the
    physics step when every step is published; a joint state lost on the way does not widen it,
    once two consecutive ones have come in).
    Commands and steps are matched in either arrival order, among the last ``keep`` of each; each
    step places one command. A command the simulator never applied (rejected, or replaced before
    its step) is not placed."""

    def __init__(self, max_force: float, keep: int = 200):
        self.max_force = max_force
        self.commands: collections.deque = collections.deque(maxlen=keep)  # waiting: (forces, clamped)
        self.steps: collections.deque = collections.deque(maxlen=keep)  # unmatched: (start ns, effort)
        self.last_stamp_ns: int | None = None
        self.step_ns: int | None = None

    def clear(self) -> None:
        self.commands.clear(), self.steps.clear()
        self.last_stamp_ns = self.step_ns = None

    def command(self, forces) -> tuple[int, np.ndarray] | None:
        """A command arrived: (stamp ns, forces) if a step already shows it applied, else None."""
        forces = np.asarray(forces, dtype=float)
        clamped = np.clip(forces, -self.max_force, self.max_force)
        for k, (start, effort) in enumerate(self.steps):
            if np.array_equal(effort, clamped):
                for _ in range(k + 1):  # the older steps' commands came before this one, or never
                    self.steps.popleft()
                return start, forces
        self.commands.append((forces, clamped))
        return None

    def joint_state(self, stamp_ns: int, effort) -> tuple[int, np.ndarray] | None:
        """A joint state arrived: (stamp ns, forces) of the waiting command its step shows applied."""
        last, self.last_stamp_ns = self.last_stamp_ns, stamp_ns
        if last is None or last >= stamp_ns:  # the first state, a re-sent one, or time went back
            return None
        self.step_ns = stamp_ns - last if self.step_ns is None else min(self.step_ns, stamp_ns - last)
        start = stamp_ns - self.step_ns
        effort = np.asarray(effort, dtype=float)
        for k, (forces, clamped) in enumerate(self.commands):
            if np.array_equal(clamped, effort):
                for _ in range(k + 1):  # the older ones were replaced before they were applied
                    self.commands.popleft()
                return start, forces
        self.steps.append((start, effort))
        return None
