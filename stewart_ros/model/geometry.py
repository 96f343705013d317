"""Platform files for the usual symmetric 6-6 layout of a Stewart platform (and, in the limit, 6-3).

The hinges sit in pairs on two circles. The pairs of the base are centred at the directions
c_k = -90, 150 and 30 degrees (k = 0, 1, 2) about the base z axis; leg 2k+1 and leg 2k+2 start at

    A_{2k+1} = R_A (cos(c_k + a), sin(c_k + a), z_A),   A_{2k+2} = the same at c_k - a,

and end on the platform 60 degrees away from their base pair's centre, each at the pair of the
neighbouring leg:

    B_{2k+1} = R_B (cos(c_k + 60 - b), sin(c_k + 60 - b), z_B) in {B},   B_{2k+2} = the same at c_k - (60 - b).

a is half the angle between the two base hinges of a pair and b half the angle between the two
platform hinges of a pair (B_1 and B_6 are one pair, centred at -30 degrees). b -> 0 is the 6-3
layout, whose platform pairs meet in one point; the model refuses coincident hinges, so a real 6-3
is a small b (the joints' own size). The paper's platform is R_A = 173.87 mm, a = 15 deg,
R_B = 103.53 mm, b = 15 deg, z_A = 30.25 mm, z_B = -36.5 mm, home at 382.5 mm (:data:`PAPER`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stewart_ros.model.platform import Platform

PAIR_CENTRES_DEG = (-90.0, 150.0, 30.0)


@dataclass(frozen=True)
class SymmetricLayout:
    """The hinge layout of the module docstring; lengths in m, angles in rad."""

    base_radius: float  # R_A, m
    platform_radius: float  # R_B, m
    base_angle: float  # a, rad: half the angle between the two base hinges of a pair
    platform_angle: float  # b, rad: half the angle between the two platform hinges of a pair
    base_z: float = 0.0  # z_A, m: height of the base hinges in {A}
    platform_z: float = 0.0  # z_B, m: height of the platform hinges in {B} (below its centre of mass: < 0)


# The paper's platform (Jing & Li 2022, Table 1 and appendix): A_1 = (45, -167.94) mm and
# B_3 = (-100, -26.79) mm put the circles at 45 / sin 15 deg and 100 / cos 15 deg.
PAPER = SymmetricLayout(
    base_radius=0.045 / math.sin(math.radians(15.0)),
    platform_radius=0.1 / math.cos(math.radians(15.0)),
    base_angle=math.radians(15.0),
    platform_angle=math.radians(15.0),
    base_z=0.03025,
    platform_z=-0.0365,
)
PAPER_HOME_HEIGHT = 0.3825  # m


def hinge_points(layout: SymmetricLayout) -> tuple[np.ndarray, np.ndarray]:
    """(A (6, 3) in {A}, B (6, 3) in {B}), m, in the legs' order."""
    base, top = [], []
    for centre in np.radians(PAIR_CENTRES_DEG):
        for sign in (1.0, -1.0):
            angle = centre + sign * layout.base_angle
            base.append([layout.base_radius * math.cos(angle), layout.base_radius * math.sin(angle), layout.base_z])
            angle = centre + sign * (math.pi / 3 - layout.platform_angle)
            top.append(
                [layout.platform_radius * math.cos(angle), layout.platform_radius * math.sin(angle), layout.platform_z]
            )
    return np.array(base), np.array(top)


def layout_of(platform: Platform) -> SymmetricLayout:
    """The layout a platform's hinges follow (radii, half angles and heights of leg 1's hinges);
    ValueError if they do not follow one to 1e-9 m."""
    a, b = platform.base_points[0], platform.platform_points[0]
    base_radius, platform_radius = math.hypot(a[0], a[1]), math.hypot(b[0], b[1])
    layout = SymmetricLayout(
        base_radius=base_radius,
        platform_radius=platform_radius,
        base_angle=math.atan2(a[1], a[0]) - math.radians(PAIR_CENTRES_DEG[0]),
        platform_angle=math.pi / 3 - (math.atan2(b[1], b[0]) - math.radians(PAIR_CENTRES_DEG[0])),
        base_z=float(a[2]),
        platform_z=float(b[2]),
    )
    base, top = hinge_points(layout)
    error = max(np.abs(base - platform.base_points).max(), np.abs(top - platform.platform_points).max())
    if error > 1e-9:
        raise ValueError(f"the hinges do not follow the symmetric layout (off by {error:.3g} m)")
    return layout


def symmetric_platform(layout: SymmetricLayout, template: Platform, home_height: float | None = None) -> Platform:
    """template with the hinges of layout, and the platform origin at home_height (m) above the
    base origin (default: the template's home); validated (PlatformError: a home pose outside the
    stroke or singular, or anything else not physical)."""
    base, top = hinge_points(layout)
    home = template.home_position if home_height is None else np.array([0.0, 0.0, float(home_height)])
    return template.replace(base_points=base, platform_points=top, home_position=home)


def platform_yaml(platform: Platform, header: str = "") -> str:
    """A platform file (the format of config/paper_platform.yaml) of a Platform; header: comment lines."""
    import yaml

    def plain(value):
        return np.asarray(value, dtype=float).tolist() if isinstance(value, np.ndarray) else float(value)

    fields = {
        name: plain(getattr(platform, name))
        for name in platform.__dataclass_fields__
        if not name.startswith("payload_")
    }
    if platform.payload_mass:
        fields["payload"] = {
            "mass": plain(platform.payload_mass),
            "com": plain(platform.payload_com),
            "inertia": plain(platform.payload_inertia),
        }
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    return comment + yaml.safe_dump({"platform": fields}, sort_keys=False, default_flow_style=None)
