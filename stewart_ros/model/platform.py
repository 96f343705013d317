"""The platform as data: geometry and inertia of a 6-UPS Stewart platform, loaded from YAML.

Units are SI (REP-103): m, kg, kg*m^2, N, s. Frames:

* base frame {A}: fixed, z up; the base hinge points A_i are given in it;
* platform frame {B}: attached to the moving platform, origin at the platform's centre of mass;
  the platform hinge points B_i and the platform inertia are given in it.

An optional payload is a rigid body fixed to the platform (mass, centre of mass in {B}, inertia
about its own centre of mass in {B}'s axes). {B} stays where it is: with a payload, the centre of
mass of platform and payload lies off {B}'s origin, and the dynamics (stewart_ros.model.dynamics)
take the offset into account.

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
from typing import Any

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
    payload_mass: float = 0.0  # kg
    payload_com: np.ndarray = dataclasses.field(default_factory=lambda: _frozen(np.zeros(3)))  # (3,) in {B}, m
    # (3, 3) about the payload's centre of mass, in {B}'s axes, kg*m^2
    payload_inertia: np.ndarray = dataclasses.field(default_factory=lambda: _frozen(np.zeros((3, 3))))

    @property
    def home_rotation(self) -> np.ndarray:
        return np.eye(3)

    @property
    def rigid_mass(self) -> float:
        """Mass of the platform and its payload, kg."""
        return self.platform_mass + self.payload_mass

    @property
    def rigid_mass_moment(self) -> np.ndarray:
        """First moment of mass of the platform and its payload about {B}'s origin, in {B}, kg*m:
        rigid_mass times their centre of mass (the platform's own is at the origin)."""
        return self.payload_mass * self.payload_com

    @property
    def rigid_inertia(self) -> np.ndarray:
        """Inertia of the platform and its payload about {B}'s origin, in {B}, kg*m^2 (the payload's
        moved from its centre of mass by the parallel-axis theorem)."""
        c = self.payload_com
        return self.platform_inertia + self.payload_inertia + self.payload_mass * (c @ c * np.eye(3) - np.outer(c, c))

    def replace(self, **changes) -> "Platform":
        """A copy with some fields changed, validated again (a new payload alone: only the payload, the
        rest of the platform being valid and unchanged)."""
        platform = dataclasses.replace(self, **changes)
        if set(changes) <= {"payload_mass", "payload_com", "payload_inertia"}:
            _check_payload(platform)
        else:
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
_PAYLOAD = {"mass": "payload_mass", "com": "payload_com", "inertia": "payload_inertia"}
_ARRAYS = {
    "base_points": (6, 3),
    "platform_points": (6, 3),
    "platform_inertia": (3, 3),
    "gravity": (3,),
    "home_position": (3,),
}


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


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
    """Build and validate a Platform from a mapping with the fields of :class:`Platform`, the payload
    as an optional mapping ``payload: {mass, com, inertia}`` (every key optional, zero by default)."""
    if not isinstance(data, dict):
        raise PlatformError(f"platform: expected a mapping of fields, got {type(data).__name__}")
    fields = {f.name for f in dataclasses.fields(Platform) if not f.name.startswith("payload_")}
    unknown = sorted(set(data) - fields - {"payload"})
    if unknown:
        raise PlatformError(
            f"unknown field(s) {', '.join(unknown)}; expected {', '.join(sorted(fields | {'payload'}))}"
        )
    missing = sorted(fields - set(data))
    if missing:
        raise PlatformError(f"missing field(s): {', '.join(missing)}")
    values: dict[str, Any] = {name: _scalar(name, data[name]) for name in _SCALARS}
    values.update({name: _array(name, data[name], shape) for name, shape in _ARRAYS.items()})
    values.update(_payload_fields(data.get("payload")))
    platform = Platform(**values)
    validate(platform)
    return platform


_GEOMETRY = (
    "base_points",
    "platform_points",
    "home_position",
    "min_leg_length",
    "max_leg_length",
    "max_force",
    "gravity",
)


def same_geometry(platform: Platform, other: Platform) -> None:
    """ValueError unless both have the same geometry, stroke, force limit and gravity (what a change of
    payload at run time keeps)."""
    for name in _GEOMETRY:
        if not np.array_equal(getattr(platform, name), getattr(other, name)):
            raise ValueError(f"{name} differs: only the mass properties can change at run time")


def payload_fields(mass: float = 0.0, com=(0.0, 0.0, 0.0), inertia=((0.0,) * 3,) * 3) -> dict:
    """The Platform fields of a payload (for Platform.replace), checked for shape and finiteness."""
    return _payload_fields({"mass": mass, "com": com, "inertia": inertia})


def payload_from_values(values) -> dict:
    """The payload fields of a flat list of numbers, as the nodes' ``payload`` parameter gives it:
    [mass, cx, cy, cz] (a point mass; kg, m in {B}) or [mass, cx, cy, cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]
    (inertia in kg*m^2 about the payload's centre of mass, {B}'s axes)."""
    values = [float(v) for v in values]
    if len(values) not in (4, 10):
        raise PlatformError(
            f"payload: expected [mass, cx, cy, cz] or those and [Ixx, Iyy, Izz, Ixy, Ixz, Iyz], "
            f"got {len(values)} values"
        )
    inertia = np.zeros((3, 3))
    if len(values) == 10:
        ixx, iyy, izz, ixy, ixz, iyz = values[4:]
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return payload_fields(values[0], values[1:4], inertia)


def _payload_fields(payload) -> dict:
    if payload is None:
        return {}
    if not isinstance(payload, dict):
        raise PlatformError(f"payload: expected a mapping with mass, com and inertia, got {payload!r}")
    unknown = sorted(set(payload) - set(_PAYLOAD))
    if unknown:
        raise PlatformError(f"payload: unknown key(s) {', '.join(unknown)}; expected mass, com, inertia")
    values: dict[str, Any] = {}
    if "mass" in payload:
        values["payload_mass"] = _scalar("payload.mass", payload["mass"])
    if "com" in payload:
        values["payload_com"] = _array("payload.com", payload["com"], (3,))
    if "inertia" in payload:
        values["payload_inertia"] = _array("payload.inertia", payload["inertia"], (3, 3))
    return values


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
    _check_payload(p)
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


def _check_payload(p: Platform) -> None:
    if p.payload_mass < 0:
        raise PlatformError(f"payload.mass: must not be negative, got {p.payload_mass!r}")
    inertia = p.payload_inertia
    # np.allclose(inertia, inertia.T, rtol=1e-9, atol=1e-15), written out (a sweep checks one payload a run).
    if not np.all(np.abs(inertia - inertia.T) <= 1e-15 + 1e-9 * np.abs(inertia.T)):
        raise PlatformError(f"payload.inertia: must be symmetric, got {inertia.tolist()}")
    if p.payload_mass == 0:
        if np.any(inertia != 0):
            raise PlatformError(f"payload.inertia: a payload of zero mass has none, got {inertia.tolist()}")
        return
    eigenvalues = np.linalg.eigvalsh(inertia)
    scale = max(eigenvalues.max(), 1e-300)
    if eigenvalues.min() < -1e-12 * scale:  # zero: a point mass
        raise PlatformError(f"payload.inertia: must be positive semi-definite, eigenvalues {eigenvalues.tolist()}")
    if eigenvalues[0] + eigenvalues[1] < eigenvalues[2] * (1 - 1e-9):
        raise PlatformError(f"payload.inertia: principal moments {eigenvalues.tolist()} violate I1 + I2 >= I3")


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
            raise PlatformError(
                f"home_position: leg {i + 1} is {length:.6g} m long there, outside the stroke "
                f"[{p.min_leg_length:g}, {p.max_leg_length:g}] m"
            )
    directions = legs / lengths[:, None]
    jacobian = np.hstack([directions, np.cross(p.platform_points, directions)])
    singular = np.linalg.svd(jacobian, compute_uv=False)
    condition = singular[0] / singular[-1] if singular[-1] > 0 else math.inf
    if condition > SINGULAR_CONDITION:
        raise PlatformError(
            f"home_position: the platform is singular there (cond(J) = {condition:.3g}): the legs "
            "cannot hold it in every direction"
        )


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
