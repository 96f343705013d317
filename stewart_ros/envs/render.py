"""The environments' rgb_array frame: the platform drawn with numpy alone (no display, no GL), in the
look of the Rerun viewer (stewart_ros.viz.scene): the base and the platform as hexagons through
their hinges, the legs as segments coloured by their force, red in extension, blue in compression,
grey at none (full colour at FORCE_SCALE of max_force).

The view is orthographic, from AZIMUTH about the base's z axis and ELEVATION above its xy plane.
"""

from __future__ import annotations

import numpy as np

from stewart_ros.model.layout import PLATFORM, STATE

HEIGHT, WIDTH = 240, 320
PIXELS_PER_METRE = 420.0
AZIMUTH, ELEVATION = np.radians(30.0), np.radians(20.0)
FORCE_SCALE = 0.1  # of max_force: a leg at or beyond it is drawn in full colour
BACKGROUND = np.array([250, 250, 250], dtype=np.uint8)
BASE_COLOUR = np.array([90, 90, 90])
PLATFORM_COLOUR = np.array([30, 60, 140])
NO_FORCE, EXTENSION, COMPRESSION = np.array([170, 170, 170]), np.array([220, 30, 30]), np.array([30, 90, 230])


def _project(points: np.ndarray) -> np.ndarray:
    """(n, 2) pixel coordinates (column, row) of points (n, 3) in the base frame, m."""
    c, s = np.cos(AZIMUTH), np.sin(AZIMUTH)
    across = c * points[:, 0] - s * points[:, 1]
    depth = s * points[:, 0] + c * points[:, 1]
    up = points[:, 2] * np.cos(ELEVATION) + depth * np.sin(ELEVATION)
    return np.stack([WIDTH / 2 + PIXELS_PER_METRE * across, HEIGHT - 40 - PIXELS_PER_METRE * up], axis=1)


def _segment(image: np.ndarray, start: np.ndarray, end: np.ndarray, colour: np.ndarray, radius: int) -> None:
    """A segment of ``radius`` px between two pixel positions, clipped to the image."""
    count = int(np.ceil(np.hypot(*(end - start)))) + 1
    t = np.linspace(0.0, 1.0, count)[:, None]
    centres = np.rint(start + t * (end - start)).astype(int)
    offsets = np.array(
        [
            (dx, dy)
            for dx in range(-radius, radius + 1)
            for dy in range(-radius, radius + 1)
            if dx * dx + dy * dy <= radius * radius
        ]
    )
    pixels = (centres[:, None, :] + offsets[None]).reshape(-1, 2)
    inside = (pixels[:, 0] >= 0) & (pixels[:, 0] < WIDTH) & (pixels[:, 1] >= 0) & (pixels[:, 1] < HEIGHT)
    pixels = pixels[inside]
    image[pixels[:, 1], pixels[:, 0]] = colour.astype(np.uint8)


def leg_colour(force: float, max_force: float) -> np.ndarray:
    """RGB (0-255) of a leg under ``force`` N: grey at 0, towards red (+) or blue (-)."""
    share = min(abs(force) / (FORCE_SCALE * max_force), 1.0)
    towards = EXTENSION if force > 0 else COMPRESSION
    return np.rint(NO_FORCE + share * (towards - NO_FORCE))


def draw_platform(constants: np.ndarray, x: np.ndarray, forces: np.ndarray, max_force: float) -> np.ndarray:
    """(HEIGHT, WIDTH, 3) uint8: the platform of ``constants`` (layout.PLATFORM) at the packed state x
    (layout.STATE) under the leg forces ``forces`` (6, N)."""
    image = np.empty((HEIGHT, WIDTH, 3), dtype=np.uint8)
    image[:] = BACKGROUND
    base = constants[PLATFORM.base_points].reshape(6, 3)
    rotation = x[STATE.rotation].reshape(3, 3)
    hinges = x[STATE.position] + constants[PLATFORM.platform_points].reshape(6, 3) @ rotation.T
    base_px, hinges_px = _project(base), _project(hinges)
    for i in range(6):
        _segment(image, base_px[i], base_px[(i + 1) % 6], BASE_COLOUR, 2)
    for i in range(6):
        _segment(image, base_px[i], hinges_px[i], leg_colour(float(forces[i]), max_force), 2)
    for i in range(6):
        _segment(image, hinges_px[i], hinges_px[(i + 1) % 6], PLATFORM_COLOUR, 2)
    return image
