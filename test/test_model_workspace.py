"""The workspace map (stewart_ros.model.workspace, `stewart-ros workspace`) against an independent
reference written from the contract (test/reference.py: leg lengths, cond(J), and holding forces by
virtual work), against forward kinematics (every reachable point comes back from its leg lengths),
and against the invariants a designer relies on (home inside; a tighter stroke, a smaller region)."""

import numpy as np
import pytest

from stewart_ros.apps import cli
from stewart_ros.model.kinematics import forward_kinematics, leg_lengths
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.workspace import constant_orientation_workspace

import reference

STEP = 0.01  # m: coarse, for speed; the command's default is 5 mm


@pytest.fixture(scope="module")
def workspace():
    return constant_orientation_workspace(paper_platform(), step=STEP)


def grid_points(w) -> np.ndarray:
    return np.stack(np.meshgrid(w.x, w.y, w.z, indexing="ij"), axis=-1).reshape(-1, 3)


def test_reachable_is_what_the_reference_says(workspace):
    points = grid_points(workspace)
    lengths, condition = reference.legs_and_conditions(points, np.broadcast_to(np.eye(3), (len(points), 3, 3)))
    contract = reference.CONTRACT
    above = points[:, 2] > np.max(contract.base_points[:, 2] - contract.platform_points[:, 2])
    expected = (
        np.all((lengths >= contract.min_length) & (lengths <= contract.max_length), axis=1)
        & (condition <= workspace.max_condition)
        & above
    )
    assert expected.sum() > 1000
    np.testing.assert_array_equal(workspace.reachable.reshape(-1), expected)
    np.testing.assert_allclose(workspace.condition.reshape(-1)[expected], condition[expected], rtol=1e-9)


def test_every_reachable_point_comes_back_from_its_leg_lengths(workspace):
    platform = paper_platform()
    points = workspace.points()
    for point in points[np.random.default_rng(3).choice(len(points), 40, replace=False)]:
        result = forward_kinematics(platform, leg_lengths(platform, point, np.eye(3)))
        assert result.converged, point
        np.testing.assert_allclose(result.position, point, rtol=0, atol=1e-9)
        np.testing.assert_allclose(result.rotation, np.eye(3), rtol=0, atol=1e-9)


def test_the_holding_forces_are_those_of_virtual_work(workspace):
    points = workspace.points()
    index = np.random.default_rng(5).choice(len(points), 10, replace=False)
    i, j, k = (np.nonzero(workspace.reachable)[n][index] for n in range(3))
    for point, forces in zip(points[index], workspace.holding_forces[i, j, k]):
        np.testing.assert_allclose(forces, reference.holding_forces(point), rtol=0, atol=1e-5)


def test_home_is_inside_and_a_tighter_stroke_shrinks_the_region(workspace):
    platform = paper_platform()
    home = [
        int(np.argmin(np.abs(axis - platform.home_position[n])))
        for n, axis in enumerate((workspace.x, workspace.y, workspace.z))
    ]
    assert workspace.reachable[tuple(home)]
    lows, highs = workspace.extent().T
    assert np.all(lows < platform.home_position) and np.all(platform.home_position < highs)
    tighter = constant_orientation_workspace(platform.replace(max_leg_length=0.38), step=STEP)
    assert tighter.volume < workspace.volume

    # Both grids are aligned on home with one step: their points are nodes of one lattice.
    def nodes(w):
        return {tuple(n) for n in np.round((w.points() - platform.home_position) / STEP).astype(int)}

    assert nodes(tighter) < nodes(workspace)


def test_the_command_prints_the_extent_and_writes_the_map(tmp_path, capsys):
    assert cli.main(["workspace", "-o", str(tmp_path), "--step", "0.02"]) == 0
    printed = capsys.readouterr().out
    assert "volume:" in printed and "x:" in printed and "z:" in printed
    data = np.load(tmp_path / "workspace.npz")
    assert data["reachable"].any() and (tmp_path / "workspace.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cli.main(["workspace", "-o", str(tmp_path / "bad"), "--step", "0"]) == 2
