"""The packed arrays' layouts (stewart_ros.model.layout), written once and used everywhere.

Oracles: the objects the arrays pack (PlatformState's and TrajectorySample's fields, a Platform's
attributes), an interpreter check of what numba compiles from the names, and the source tree, read
here for literal offsets of the packed arrays outside the layout module.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from stewart_ros.model import layout
from stewart_ros.model.dynamics import packed_constants
from stewart_ros.model.layout import LOADS, PLATFORM, POINT, SAMPLE, STATE, fields, pack_fields, pack_loads
from stewart_ros.model.platform import paper_platform, payload_fields
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import PaperSectionIV, SampledTrajectory, TrajectorySample
from stewart_ros.sim.simulation import Simulation, SimulationConfig

REPO = Path(__file__).resolve().parent.parent
LAYOUTS = {
    "STATE": (STATE, 18),
    "SAMPLE": (SAMPLE, 24),
    "POINT": (POINT, 25),
    "PLATFORM": (PLATFORM, 60),
    "LOADS": (LOADS, 15),
}


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_the_fields_tile_the_array_in_order(name):
    fields_of, size = LAYOUTS[name]
    assert getattr(layout, f"{name}_SIZE") == size
    covered = []
    for index in fields_of:
        covered += [index] if isinstance(index, int) else list(range(index.start, index.stop))
    assert covered == list(range(size)), (name, covered)


def test_a_packed_state_is_platform_state_in_its_order():
    rng = np.random.default_rng(1)
    state = PlatformState(rng.normal(size=3), rng.normal(size=(3, 3)), rng.normal(size=3), rng.normal(size=3))
    packed = state.packed()
    assert STATE._fields == PlatformState._fields
    for name, view in zip(STATE._fields, fields(packed, STATE)):
        assert np.array_equal(view, getattr(state, name)), name
    assert np.array_equal(packed[STATE.rotation], state.rotation.ravel())  # row major
    batch = np.stack([packed, 2 * packed])
    assert np.array_equal(
        PlatformState(*fields(batch, STATE)).rotation[1], 2 * state.rotation
    )  # any leading dimensions


def test_a_sample_begins_with_a_state_and_a_point_with_its_time():
    assert SAMPLE._fields == TrajectorySample._fields
    assert all(getattr(SAMPLE, name) == getattr(STATE, name) for name in STATE._fields)
    assert POINT.time == 0 and all(
        getattr(POINT, name) == slice(s.start + 1, s.stop + 1) for name, s in SAMPLE._asdict().items()
    )
    home = paper_platform().home_position
    sample = PaperSectionIV(home)(np.array(0.4))
    packed = pack_fields(np.empty(layout.SAMPLE_SIZE), SAMPLE, sample)
    for name in SAMPLE._fields:
        assert np.array_equal(
            np.reshape(packed[getattr(SAMPLE, name)], np.shape(getattr(sample, name))), getattr(sample, name)
        )
    times = np.array([0.0, 0.5, 1.0])
    trajectory = SampledTrajectory(times, *PaperSectionIV(home)(times))
    assert np.array_equal(trajectory.points[:, POINT.time], times)
    assert np.array_equal(
        trajectory.points[1, POINT.rotation].reshape(3, 3), PaperSectionIV(home)(np.array(0.5)).rotation
    )


def test_the_platform_constants_are_the_platforms_numbers():
    platform = dataclasses.replace(
        paper_platform(), **payload_fields(0.5, (0.01, 0.02, 0.03), np.diag([1e-3, 2e-3, 3e-3]))
    )
    constants = packed_constants(platform)
    assert constants.shape == (layout.PLATFORM_SIZE,) and not constants.flags.writeable
    expected = {
        "base_points": platform.base_points,
        "platform_points": platform.platform_points,
        "inertia": platform.rigid_inertia,
        "gravity": platform.gravity,
        "mass": platform.platform_mass + 0.5,
        "cylinder_mass": platform.cylinder_mass,
        "piston_mass": platform.piston_mass,
        "cylinder_com_distance": platform.cylinder_com_distance,
        "piston_com_distance": platform.piston_com_distance,
        "leg_transverse_inertia": platform.leg_transverse_inertia,
        "mass_moment": 0.5 * np.array([0.01, 0.02, 0.03]),
        "min_leg_length": platform.min_leg_length,
        "max_leg_length": platform.max_leg_length,
        "max_force": platform.max_force,
    }
    assert set(expected) == set(PLATFORM._fields)
    for name, value in expected.items():
        assert np.array_equal(layout.field(constants, PLATFORM, name), value), name


def test_loads_are_packed_by_name_and_refuse_a_coulomb_velocity_of_zero():
    loads = pack_loads([1, 2, 3, 4, 5, 6], [7, 8, 9, 10, 11, 12], 13.0, 14.0, 15.0)
    assert loads.tolist() == list(range(1, 16))
    assert loads[LOADS.coulomb_velocity] == 15.0 and loads[LOADS.body_wrench].tolist() == [7, 8, 9, 10, 11, 12]
    assert not np.any(layout.no_loads()[: LOADS.coulomb_velocity])
    with pytest.raises(ValueError, match="coulomb_velocity"):
        pack_loads(coulomb_velocity=0.0)


def test_a_change_of_wrench_repacks_nothing_of_the_platform():
    """Plumbing: the simulation keeps the platform's cached constants whatever the wrench, and writes
    the wrench into its loads in place."""
    platform = paper_platform()
    simulation = Simulation(platform, SimulationConfig(viscous_friction=3.0))
    constants, loads = simulation._constants, simulation._loads
    simulation.set_wrench([1.0, 2.0, 3.0, 0.1, 0.2, 0.3], "platform")
    simulation.step(1_000_000)
    assert simulation._constants is constants is packed_constants(platform)
    assert simulation._loads is loads
    assert loads[LOADS.body_wrench].tolist() == [1.0, 2.0, 3.0, 0.1, 0.2, 0.3] and not np.any(loads[LOADS.base_wrench])
    assert loads[LOADS.viscous_friction] == 3.0


def test_numba_compiles_the_names_to_the_literal_indices():
    """Numba freezes the layouts (global NamedTuples of ints and slices) as constants: a kernel reading
    a field by name gives what the interpreter gives, on a read-only and a writable array."""
    from stewart_ros.model.jit import njit

    @njit(cache=False)
    def read(constants, x):
        return (
            constants[PLATFORM.mass]
            + constants[PLATFORM.base_points.start + 4]
            + x[STATE.rotation].reshape((3, 3))[2, 1]
            + x[STATE.velocity][1]
        )

    constants, x = np.arange(60.0), np.arange(18.0)
    expected = 48.0 + 4.0 + 10.0 + 13.0
    assert read(constants, x) == expected
    constants.setflags(write=False)
    assert read(constants, x) == expected


def test_a_batch_is_the_layout_with_a_leading_axis():
    """Per-run parameters as packed arrays (B, SIZE): row b of the constants and the loads is run b's,
    the view a single-run kernel takes. A loop over the rows, compiled, steps three platforms (payloads
    apart) under three loads (none; a wrench in {A}; one in {B} and friction) as three simulations
    stepped one by one do, bit for bit. (Plumbing: the same kernel, fed by rows instead of objects.)"""
    from stewart_ros.model.integrators import rk4_into
    from stewart_ros.model.jit import njit

    @njit(cache=False)  # a test's kernel calls the package's: numba's cache would not see those change
    def batch_rk4(constants, loads, states, forces, h, out):
        for b in range(states.shape[0]):
            rk4_into(constants[b], loads[b], states[b], forces[b], forces[b], forces[b], h, out[b])

    base = paper_platform()
    platforms = [
        base,
        dataclasses.replace(base, **payload_fields(0.5, (0.01, 0.0, 0.02))),
        dataclasses.replace(base, **payload_fields(1.0, (0.0, 0.01, 0.03))),
    ]
    wrenches = [
        (None, "base"),
        ([1.0, 0.0, -2.0, 0.0, 0.1, 0.0], "base"),
        ([0.0, 1.0, 0.0, 0.02, 0.0, 0.0], "platform"),
    ]
    frictions = [0.0, 0.0, 20.0]
    constants = np.stack([packed_constants(p) for p in platforms])
    constants.setflags(write=False)
    loads = np.stack(
        [
            pack_loads(w if frame == "base" else None, w if frame == "platform" else None, viscous_friction=f)
            for (w, frame), f in zip(wrenches, frictions)
        ]
    )
    states = np.stack([PlatformState.at_rest(base.home_position + [0.0, 0.0, 0.01 * b]).packed() for b in range(3)])
    forces = np.array([np.full(6, 3.0), np.full(6, 3.5), np.linspace(2.0, 4.0, 6)])
    out = np.empty_like(states)
    batch_rk4(constants, loads, states, forces, 1e-3, out)
    for b, platform in enumerate(platforms):
        simulation = Simulation(
            platform,
            SimulationConfig(viscous_friction=frictions[b], commands_expire=False),
            PlatformState.from_packed(states[b]),
        )
        if wrenches[b][0] is not None:
            simulation.set_wrench(*wrenches[b])
        simulation.set_command(forces[b])
        simulation.step(1_000_000)
        assert np.array_equal(simulation.packed_state, out[b]), b
    assert not np.array_equal(out[0], out[1]) and not np.array_equal(out[1], out[2])


# -- no literal offsets of the packed arrays outside the layout module -------------------------------

# Slices and offsets that are fields of a packed state, sample or point, and indexing of the constants
# and loads by number. (A 6-vector's halves, [:3] and [3:], are not among them: a twist or a wrench.)
LITERAL = re.compile(
    "|".join(
        [
            r"\[(?:\.\.\., |:, )?(?:0:3|3:12|12:15|15:18|18:21|21:24|0:12|12:18|18:24|:18|:24)\]",  # x[3:12], x[:, 12:15], x[:18]
            r"\b(?:12|15|18|21) \+ (?:a|i|k)\b",  # out[18 + a]
            r"\bconstants\[\d",  # constants[48]
            r"\bloads\[\d",
        ]
    )
)
SCANNED = ("stewart_ros", "bench", "test", "tools")
ALLOWED = {"stewart_ros/model/layout.py", "test/test_model_layout.py"}


def test_no_literal_offsets_of_the_packed_arrays_outside_the_layout():
    found = []
    for top in SCANNED:
        for path in sorted((REPO / top).rglob("*.py")):
            relative = path.relative_to(REPO).as_posix()
            if relative in ALLOWED or "node_modules" in relative:
                continue
            for number, line in enumerate(path.read_text().splitlines(), 1):
                if LITERAL.search(line):
                    found.append(f"{relative}:{number}: {line.strip()}")
    assert not found, "literal offsets of packed arrays (use stewart_ros.model.layout):\n" + "\n".join(found)


def test_the_scan_finds_literal_offsets():
    for line in (
        "p = x[0:3]",
        "R = x[:, 3:12]",
        "out[18 + a] = 0.0",
        "m = constants[48]",
        "s = x[..., 12:15]",
        "y = x[:18]",
    ):
        assert LITERAL.search(line), line
    for line in ("linear, angular = twist[:3], twist[3:]", "x[STATE.rotation]", "acc[0, :3]", "blob[:12]"):
        assert not LITERAL.search(line), line
