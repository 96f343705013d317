"""The reward of the stewart_ros environments, per step, from the state at the step's end:

    r = tracking_weight * exp(-(|e_p| / position_scale)^2 - (|e_o| / orientation_scale)^2)
        - effort_weight * mean over the step's control periods of sum_i (tau_i / max_force)^2 / 6

e_p (m) and e_o (rad) are the position and orientation errors of the observation (the reference
against what the sensors measure), tau_i the leg forces held (after the clamp). The tracking term is
in (0, tracking_weight]: 1 on the reference, about 0.37 at one position_scale off; so an episode
cut short by an end stop loses the reward of the steps it does not reach, and no policy gains by
ending it. The effort term is 1 for every leg at its force limit throughout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stewart_ros.sim.env_kernels import EFFORT, ORIENTATION_ERROR, POSITION_ERROR


@dataclass(frozen=True)
class RewardWeights:
    """The reward's weights and scales (the environments' options of the same names)."""

    tracking_weight: float = 1.0
    position_scale: float = 5e-3  # m
    orientation_scale: float = 2e-2  # rad
    effort_weight: float = 1.0

    def __post_init__(self):
        for name in ("tracking_weight", "effort_weight"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
        for name in ("position_scale", "orientation_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a finite number > 0 (m or rad), got {value!r}")


def reward(weights: RewardWeights, terms: np.ndarray) -> np.ndarray:
    """The rewards (N,) of steps whose terms (N, env_kernels.TERMS_SIZE) the kernel wrote."""
    position = terms[:, POSITION_ERROR] / weights.position_scale
    orientation = terms[:, ORIENTATION_ERROR] / weights.orientation_scale
    return (
        weights.tracking_weight * np.exp(-(position * position) - orientation * orientation)
        - weights.effort_weight * terms[:, EFFORT]
    )
