"""The platform's state: the pose of the platform frame in the base frame and its twist, SI units, as
a named tuple (``PlatformState``) and in the packed layout the kernels take (layout.STATE)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stewart_ros.model.layout import STATE


class PlatformState(NamedTuple):
    """Platform state: pose of the platform frame and its twist, SI units, base frame."""

    position: np.ndarray  # (3,) m
    rotation: np.ndarray  # (3, 3)
    velocity: np.ndarray  # (3,) m/s, of the platform origin (centre of mass)
    angular_velocity: np.ndarray  # (3,) rad/s

    @classmethod
    def at_rest(cls, position, rotation=None) -> "PlatformState":
        return cls(
            np.array(position, dtype=float),
            np.eye(3) if rotation is None else np.array(rotation, dtype=float),
            np.zeros(3),
            np.zeros(3),
        )

    def is_finite(self) -> bool:
        return bool(all(np.all(np.isfinite(x)) for x in self))

    def packed(self) -> np.ndarray:
        """The state as one array in the layout of layout.STATE (its fields in this order, the rotation
        row major): what the compiled kernels take."""
        return np.concatenate([np.ravel(x) for x in self]).astype(float)

    @classmethod
    def from_packed(cls, x: np.ndarray) -> "PlatformState":
        """A state of its own (copies) from a packed one (layout.STATE)."""
        return state_views(np.array(x, dtype=float))


def state_views(x: np.ndarray) -> PlatformState:
    """The state (views) of a packed one (layout.STATE), written out: layout.fields costs ~2 us more a
    call, a seventh of an RK4 step."""
    return PlatformState(
        x[STATE.position], x[STATE.rotation].reshape(3, 3), x[STATE.velocity], x[STATE.angular_velocity]
    )
