"""Leg forces that hold the contract's platform at rest, from test/reference.py (virtual work on the
platform file), for the tests of the loop."""

import numpy as np

import reference


def holding_forces(platform, position, rotation=np.eye(3)) -> np.ndarray:
    """Leg forces that hold the platform at rest (reference: virtual work on the platform file)."""
    assert platform.max_force == reference.CONTRACT.max_force  # the platform of config/paper_platform.yaml
    return reference.holding_forces(position, rotation)
