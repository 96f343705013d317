"""The platform as data: geometry and inertia of a 6-UPS Stewart platform, loaded from YAML.

Units are SI (REP-103): m, kg, kg*m^2, N, s. Frames:

* base frame {A}: fixed, z up; the base hinge points A_i are given in it;
* platform frame {B}: attached to the moving platform, origin at the platform's centre of mass;
  the platform hinge points B_i and the platform inertia are given in it.

Each leg i is two bodies: a cylinder (mass m_i1, centre of mass c_i1 from A_i along the leg) that
turns about A_i, and a piston (mass m_i2, centre of mass c_i2 from B_i back along the leg) that slides
in it with the same angular velocity. ``leg_transverse_inertia`` (I_xxi) is the sum of both bodies'
transverse moments of inertia about their own centres of mass; neither body has inertia about the leg
axis (legs do not spin). The actuator force acts along the leg, positive = extension.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import yaml


class PlatformError(ValueError):
    """A platform description that is missing, malformed or not physical."""


# eq=False: identity semantics, so a Platform can key caches (its arrays are not hashable).
@dataclasses.dataclass(frozen=True, eq=False)
class Platform:
    """Geometry and inertia of one platform, SI units (see the module docstring for frames)."""

    base_points: np.ndarray  # (6, 3) A_i in {A}, m
    platform_points: np.ndarray  # (6, 3) B_i in {B}, m
    platform_mass: float  # m, kg
    platform_inertia: np.ndarray  # (3, 3) about the centre of mass, in {B}, kg*m^2
    cylinder_mass: float  # m_i1, kg
    piston_mass: float  # m_i2, kg
    cylinder_com_distance: float  # c_i1, m from A_i
    piston_com_distance: float  # c_i2, m from B_i
    leg_transverse_inertia: float  # I_xxi, kg*m^2
    gravity: np.ndarray  # (3,) gravitational acceleration in {A}, m/s^2
    home_position: np.ndarray  # (3,) platform origin at home (identity rotation), m
    min_leg_length: float  # m
    max_leg_length: float  # m
    max_force: float  # N, per actuator

    @property
    def home_rotation(self) -> np.ndarray:
        return np.eye(3)

    def replace(self, **changes) -> "Platform":
        """A copy with some fields changed, validated again."""
        platform = dataclasses.replace(self, **changes)
        validate(platform)
        return platform


_SCALARS = (
    "platform_mass",
    "cylinder_mass",
    "piston_mass",
    "cylinder_com_distance",
    "piston_com_distance",
    "leg_transverse_inertia",
    "min_leg_length",
    "max_leg_length",
    "max_force",
)
_ARRAYS = {
    "base_points": (6, 3),
    "platform_points": (6, 3),
    "platform_inertia": (3, 3),
    "gravity": (3,),
    "home_position": (3,),
}


def _array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise PlatformError(f"{name}: expected numbers of shape {shape}, got {value!r}") from None
    if array.shape != shape:
        raise PlatformError(f"{name}: expected shape {shape}, got {array.shape} from {value!r}")
    if not np.all(np.isfinite(array)):
        raise PlatformError(f"{name}: every value must be finite, got {value!r}")
    array.setflags(write=False)
    return array


def _scalar(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PlatformError(f"{name}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise PlatformError(f"{name}: must be finite, got {value!r}")
    return float(value)


def platform_from_dict(data: dict) -> Platform:
    """Build and validate a Platform from a mapping with the fields of :class:`Platform`."""
    if not isinstance(data, dict):
        raise PlatformError(f"platform: expected a mapping of fields, got {type(data).__name__}")
    fields = {f.name for f in dataclasses.fields(Platform)}
    unknown = sorted(set(data) - fields)
    if unknown:
        raise PlatformError(f"unknown field(s) {', '.join(unknown)}; expected {', '.join(sorted(fields))}")
    missing = sorted(fields - set(data))
    if missing:
        raise PlatformError(f"missing field(s): {', '.join(missing)}")
    values = {name: _scalar(name, data[name]) for name in _SCALARS}
    values.update({name: _array(name, data[name], shape) for name, shape in _ARRAYS.items()})
    platform = Platform(**values)
    validate(platform)
    return platform


def validate(platform: Platform) -> None:
    """Raise PlatformError naming the first field whose value is not physical."""
    p = platform
    for name in ("platform_mass", "cylinder_mass", "piston_mass", "max_force"):
        if getattr(p, name) <= 0:
            raise PlatformError(f"{name}: must be positive, got {getattr(p, name)!r}")
    for name in ("cylinder_com_distance", "piston_com_distance", "leg_transverse_inertia"):
        if getattr(p, name) < 0:
            raise PlatformError(f"{name}: must not be negative, got {getattr(p, name)!r}")
    inertia = p.platform_inertia
    if not np.allclose(inertia, inertia.T, rtol=1e-9, atol=1e-15):
        raise PlatformError(f"platform_inertia: must be symmetric, got {inertia.tolist()}")
    eigenvalues = np.linalg.eigvalsh(inertia)
    if eigenvalues.min() <= 0:
        raise PlatformError(f"platform_inertia: must be positive definite, eigenvalues {eigenvalues.tolist()}")
    # A rigid body's principal moments obey the triangle inequality.
    if eigenvalues[0] + eigenvalues[1] < eigenvalues[2] * (1 - 1e-9):
        raise PlatformError(f"platform_inertia: principal moments {eigenvalues.tolist()} violate I1 + I2 >= I3")
    for name in ("base_points", "platform_points"):
        _check_hinges(name, getattr(p, name))
    if not p.min_leg_length < p.max_leg_length:
        raise PlatformError(
            f"min_leg_length: must be less than max_leg_length, got {p.min_leg_length!r} >= {p.max_leg_length!r}"
        )
    for name in ("cylinder_com_distance", "piston_com_distance"):
        if getattr(p, name) >= p.min_leg_length:
            raise PlatformError(
                f"{name}: must be shorter than min_leg_length {p.min_leg_length!r}, got {getattr(p, name)!r}"
            )
    if np.linalg.norm(p.gravity) > 1e3:
        raise PlatformError(f"gravity: {p.gravity.tolist()} m/s^2 is not plausible (units are m/s^2)")
    _check_home(p)


# cond(J) at home beyond this: singular for any purpose (the paper's platform has 35; a 90 degree turn
# about z, its singularity, gives 1e16).
SINGULAR_CONDITION = 1e6


def _check_home(p: Platform) -> None:
    """The home pose must be one the platform can stand in: every leg within its stroke, and the
    Jacobian far from singular."""
    # Written out here (kinematics imports this module): l_i = |p + B_i - A_i| at identity rotation,
    # J's rows [s_i, B_i x s_i] with s_i the unit leg vector.
    legs = p.home_position + p.platform_points - p.base_points
    lengths = np.linalg.norm(legs, axis=1)
    for i, length in enumerate(lengths):
        if not p.min_leg_length <= length <= p.max_leg_length:
            raise PlatformError(f"home_position: leg {i + 1} is {length:.6g} m long there, outside the stroke "
                                f"[{p.min_leg_length:g}, {p.max_leg_length:g}] m")
    directions = legs / lengths[:, None]
    jacobian = np.hstack([directions, np.cross(p.platform_points, directions)])
    singular = np.linalg.svd(jacobian, compute_uv=False)
    condition = singular[0] / singular[-1] if singular[-1] > 0 else math.inf
    if condition > SINGULAR_CONDITION:
        raise PlatformError(f"home_position: the platform is singular there (cond(J) = {condition:.3g}): the legs "
                            "cannot hold it in every direction")


def _check_hinges(name: str, points: np.ndarray) -> None:
    distances = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    distances[np.diag_indices(6)] = np.inf
    i, j = np.unravel_index(np.argmin(distances), distances.shape)
    scale = np.max(np.linalg.norm(points - points.mean(axis=0), axis=1))
    if distances[i, j] <= 1e-9 * max(scale, 1.0):
        raise PlatformError(f"{name}: hinge points {i + 1} and {j + 1} coincide at {points[i].tolist()}")
    singular = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    if singular[1] <= 1e-9 * singular[0]:
        raise PlatformError(f"{name}: the six hinge points lie on one line: {points.tolist()}")


def load_platform(path: str | Path) -> Platform:
    """Load a platform YAML file (top-level key ``platform``); errors name the file and the field."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise PlatformError(f"{path}: cannot read platform file: {error.strerror}") from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise PlatformError(f"{path}: not valid YAML: {error}") from None
    if not isinstance(document, dict) or "platform" not in document:
        raise PlatformError(f"{path}: expected a top-level key 'platform'")
    try:
        return platform_from_dict(document["platform"])
    except PlatformError as error:
        raise PlatformError(f"{path}: {error}") from None


def default_platform_path() -> Path:
    """The installed (or source-tree) paper platform, config/paper_platform.yaml."""
    from stewart_ros.resources import share_path

    return share_path("config", "paper_platform.yaml")


def paper_platform() -> Platform:
    """The platform of Jing & Li (2022), from config/paper_platform.yaml."""
    return load_platform(default_platform_path())
