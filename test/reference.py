"""A reference written for the tests from the contract alone (msg_docs/README.md, the README's model
interpretation and the platform file read as YAML), using none of stewart_ros: the oracles that must
be independent of the code they check.

* ``legs_and_condition``: leg lengths |p + R B_i - A_i| and cond(J), J's rows [s_i, (R B_i) x s_i].
* ``potential_energy``: gravity on the platform (its centre of mass at the frame origin), a payload
  (its mass at its centre of mass, given in the platform frame), each cylinder (c1 from A_i along the
  leg) and each piston (c2 from B_i back along the leg).
* ``holding_forces``: the leg forces that hold a pose at rest, by virtual work: J^T tau = dV/dx, the
  gradient in the base-frame twist coordinates (position, small rotation) by central differences.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

PLATFORM_FILE = Path(__file__).resolve().parent.parent / "config" / "paper_platform.yaml"


class Contract:
    """The platform file's fields as arrays (SI units, base frame; B_i in the platform frame)."""

    def __init__(self, path: Path = PLATFORM_FILE):
        data = yaml.safe_load(Path(path).read_text())["platform"]
        self.base_points, self.platform_points = np.array(data["base_points"]), np.array(data["platform_points"])
        self.min_length, self.max_length = float(data["min_leg_length"]), float(data["max_leg_length"])
        self.home = np.array(data["home_position"], dtype=float)
        self.max_force = float(data["max_force"])
        self.gravity = np.array(data["gravity"], dtype=float)
        self.platform_mass, self.cylinder_mass, self.piston_mass = (
            data["platform_mass"],
            data["cylinder_mass"],
            data["piston_mass"],
        )
        self.c1, self.c2 = data["cylinder_com_distance"], data["piston_com_distance"]
        payload = data.get("payload", {})
        self.payload_mass = float(payload.get("mass", 0.0))
        self.payload_com = np.array(payload.get("com", [0.0, 0.0, 0.0]), dtype=float)

    def with_payload(self, mass: float, com) -> "Contract":
        """A copy carrying a payload of ``mass`` kg at ``com`` (m, platform frame)."""
        other = copy.copy(self)
        other.payload_mass, other.payload_com = float(mass), np.asarray(com, dtype=float)
        return other


CONTRACT = Contract()


def legs(position, rotation, contract: Contract = CONTRACT) -> tuple[np.ndarray, np.ndarray]:
    """(offsets R B_i (6, 3), leg vectors A_i -> B_i (6, 3)), m, base frame."""
    offsets = contract.platform_points @ np.asarray(rotation, float).T
    return offsets, np.asarray(position, float) + offsets - contract.base_points


def legs_and_condition(position, rotation, contract: Contract = CONTRACT) -> tuple[np.ndarray, float]:
    offsets, vectors = legs(position, rotation, contract)
    with np.errstate(all="ignore"):
        lengths = np.linalg.norm(vectors, axis=1)
        directions = vectors / lengths[:, None]
        J = np.hstack([directions, np.cross(offsets, directions)])
        if not np.all(np.isfinite(J)):
            return lengths, math.inf
        singular = np.linalg.svd(J, compute_uv=False)
        return lengths, float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf


def legs_and_conditions(positions, rotations, contract: Contract = CONTRACT) -> tuple[np.ndarray, np.ndarray]:
    """legs_and_condition for many poses at once: lengths (N, 6), cond(J) (N,)."""
    positions, rotations = np.asarray(positions, float), np.asarray(rotations, float)
    offsets = np.einsum("nij,kj->nki", rotations, contract.platform_points)
    vectors = positions[:, None, :] + offsets - contract.base_points
    with np.errstate(all="ignore"):
        lengths = np.linalg.norm(vectors, axis=2)
        directions = vectors / lengths[..., None]
        J = np.concatenate([directions, np.cross(offsets, directions)], axis=2)
        finite = np.all(np.isfinite(J), axis=(1, 2))
        singular = np.linalg.svd(np.where(finite[:, None, None], J, 0.0), compute_uv=False)
        condition = np.where(finite & (singular[:, -1] > 0), singular[:, 0] / singular[:, -1], np.inf)
    return lengths, condition


def jacobian(position, rotation, contract: Contract = CONTRACT) -> np.ndarray:
    offsets, vectors = legs(position, rotation, contract)
    directions = vectors / np.linalg.norm(vectors, axis=1)[:, None]
    return np.hstack([directions, np.cross(offsets, directions)])


def potential_energy(position, rotation, contract: Contract = CONTRACT) -> float:
    """J, zero at the base frame's origin."""
    _, vectors = legs(position, rotation, contract)
    lengths = np.linalg.norm(vectors, axis=1)
    directions = vectors / lengths[:, None]
    cylinders = contract.base_points + contract.c1 * directions
    pistons = contract.base_points + (lengths - contract.c2)[:, None] * directions
    g = contract.gravity
    payload = np.asarray(position, float) + np.asarray(rotation, float) @ contract.payload_com
    return -float(
        contract.platform_mass * np.asarray(position, float) @ g
        + contract.payload_mass * payload @ g
        + np.sum(contract.cylinder_mass * cylinders @ g + contract.piston_mass * pistons @ g)
    )


def holding_forces(position, rotation=np.eye(3), contract: Contract = CONTRACT, wrench=None) -> np.ndarray:
    """N, + = extension, leg order; with an external ``wrench`` [f; n] (base frame, at the platform
    frame's origin) the legs carry the rest: J^T tau = dV/dx - w."""
    h = 1e-6
    gradient = np.empty(6)
    for k in range(6):
        step = np.zeros(6)
        step[k] = h
        turn = Rotation.from_rotvec(step[3:]).as_matrix()
        plus = potential_energy(np.asarray(position) + step[:3], turn @ rotation, contract)
        minus = potential_energy(np.asarray(position) - step[:3], turn.T @ rotation, contract)
        gradient[k] = (plus - minus) / (2 * h)
    if wrench is not None:
        gradient = gradient - np.asarray(wrench, dtype=float)
    return np.linalg.solve(jacobian(position, rotation, contract).T, gradient)
