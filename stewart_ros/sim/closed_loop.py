"""The platform under a controller in one process: every control period the controller answers the
state at t with leg forces, and the simulation advances one period under them (a zero-order hold, as
a digital controller drives a real platform). The simulator node with ``controller: computed_torque``,
``stewart_ros.simulate`` and ``stewart-ros simulate`` all step this loop, and the two-node lockstep over
DDS exchanges the same state and forces in the same order, so all of them give the same numbers.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from stewart_ros.model.state import PlatformState
from stewart_ros.sim.controller import Controller
from stewart_ros.sim.simulation import CommandRejected, Simulation

# A user's controller: (t in s, state as PlatformState) -> six leg forces (N).
ControlLaw = Callable[[float, object], np.ndarray]


class ClosedLoop:
    """A Simulation driven by a Controller (or by a control law of the user's) every control_ns."""

    def __init__(self, simulation: Simulation, controller: Controller | ControlLaw, control_ns: int):
        if control_ns <= 0:
            raise ValueError(f"the control period must be positive, got {control_ns} ns")
        self.simulation, self.controller, self.control_ns = simulation, controller, int(control_ns)
        self.commanded = False  # whether the last command() gave forces
        self.forces = np.zeros(6)  # N, the last command, before the simulation's clamp

    def command(self) -> None:
        """The controller's answer to the state now, held by the simulation from now on."""
        simulation, controller = self.simulation, self.controller
        # The controller acts on what the sensors measure (the state itself without a sensor model).
        measured = simulation.measured_state
        if isinstance(controller, Controller):
            self.commanded = controller.update(simulation.time_ns, measured)
            forces = controller.forces
        else:
            state = simulation.state if measured is simulation.packed_state else PlatformState.from_packed(measured)
            forces = np.asarray(controller(simulation.time_ns * 1e-9, state), dtype=float)
            self.commanded = True
        if self.commanded:
            self.forces[:] = forces
            try:
                simulation.set_command(forces)
            except CommandRejected:  # counted by the simulation; the last command holds
                pass

    def step(self) -> None:
        """One control period: the command for the state now, then the simulation over the period."""
        self.command()
        self.simulation.advance(self.control_ns)
