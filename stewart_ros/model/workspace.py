"""The constant-orientation workspace of a platform: where its origin can go, at one orientation,
with every leg within its stroke and the Jacobian far enough from singular; and what it costs there.

A pose is reachable when every leg length l_i = |p + R B_i - A_i| (eq. 3) lies in
[min_leg_length, max_leg_length], the platform is above its base hinges (the branch the platform
stands on), and cond(J) <= max_condition. Each leg alone allows a spherical shell of centre
A_i - R B_i; the grid covers the box of their intersection. At every reachable point the map also
holds cond(J) and the leg forces that hold the platform still there (inverse dynamics at rest:
gravity alone, N, + = extension).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stewart_ros.model.dynamics import inverse_dynamics
from stewart_ros.model.kinematics import inverse_kinematics, jacobian, jacobian_condition
from stewart_ros.model.platform import Platform


class Workspace(NamedTuple):
    x: np.ndarray  # (nx,) m, grid of the platform origin in the base frame
    y: np.ndarray  # (ny,) m
    z: np.ndarray  # (nz,) m
    rotation: np.ndarray  # (3, 3) the orientation it is taken at (platform to base)
    reachable: np.ndarray  # (nx, ny, nz) bool
    condition: np.ndarray  # (nx, ny, nz) cond(J), nan where not reachable
    holding_forces: np.ndarray  # (nx, ny, nz, 6) N, nan where not reachable
    max_condition: float

    @property
    def step(self) -> float:
        return float(self.x[1] - self.x[0])

    @property
    def volume(self) -> float:
        """m^3: reachable grid points times the volume of a grid cell."""
        return float(self.reachable.sum()) * self.step**3

    def extent(self) -> np.ndarray:
        """(3, 2) m: the smallest and largest reachable x, y and z."""
        where = np.nonzero(self.reachable)
        return np.array([[axis[i].min(), axis[i].max()] for axis, i in zip((self.x, self.y, self.z), where)])

    def points(self) -> np.ndarray:
        """(n, 3) m: the reachable grid points."""
        i, j, k = np.nonzero(self.reachable)
        return np.stack([self.x[i], self.y[j], self.z[k]], axis=1)


def constant_orientation_workspace(
    platform: Platform, rotation=None, step: float = 0.005, max_condition: float = 500.0, chunk: int = 200_000
) -> Workspace:
    """The Workspace of the module docstring on a grid of ``step`` m (aligned on the home
    position, so that home is a grid point)."""
    rotation = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    centres = platform.base_points - platform.platform_points @ rotation.T  # p where leg i has length 0
    reach = platform.max_leg_length
    low = np.max(centres, axis=0) - reach
    high = np.min(centres, axis=0) + reach
    low[2] = max(low[2], np.max(platform.base_points[:, 2] - platform.platform_points @ rotation.T[:, 2]))
    home = platform.home_position
    axes = [
        home[k] + step * np.arange(np.floor((low[k] - home[k]) / step), np.ceil((high[k] - home[k]) / step) + 1)
        for k in range(3)
    ]
    shape = tuple(len(a) for a in axes)
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    reachable = np.zeros(grid.shape[0], dtype=bool)
    condition = np.full(grid.shape[0], np.nan)
    forces = np.full((grid.shape[0], 6), np.nan)
    for start in range(0, grid.shape[0], chunk):
        positions = grid[start : start + chunk]
        lengths = inverse_kinematics(platform, positions, rotation).lengths
        within = np.all((lengths >= platform.min_leg_length) & (lengths <= platform.max_leg_length), axis=1)
        candidates = start + np.nonzero(within)[0]
        if not candidates.size:
            continue
        legs = inverse_kinematics(platform, grid[candidates], np.broadcast_to(rotation, (candidates.size, 3, 3)))
        cond = jacobian_condition(jacobian(legs))
        keep = cond <= max_condition
        chosen = candidates[keep]
        reachable[chosen] = True
        condition[chosen] = cond[keep]
        zero = np.zeros((chosen.size, 3))
        forces[chosen] = inverse_dynamics(
            platform, grid[chosen], np.broadcast_to(rotation, (chosen.size, 3, 3)), zero, zero, zero, zero
        )
    x, y, z = axes
    return Workspace(
        x,
        y,
        z,
        rotation,
        reachable.reshape(shape),
        condition.reshape(shape),
        forces.reshape(shape + (6,)),
        float(max_condition),
    )
