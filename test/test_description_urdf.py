"""The URDF of stewart_ros.description.urdf, read by an independent parser (yourdfpy) and moved by
that parser's own forward kinematics to the joint positions of ``joint_positions``: every hinge must
land where the model puts it (inverse_kinematics), the leg chains must close on the platform's
hinges, and the platform link must be the platform pose, to 1e-9 m."""

import io

import numpy as np
import pytest
import yourdfpy
from scipy.spatial.transform import Rotation

from stewart_ros.description import urdf
from stewart_ros.model.kinematics import inverse_kinematics
from stewart_ros.model.platform import paper_platform

TOLERANCE_M = 1e-9
TOLERANCE = 1e-9  # of unit vectors and rotation matrices


def parse(text: str) -> yourdfpy.URDF:
    robot = yourdfpy.URDF.load(io.BytesIO(text.encode()), load_meshes=False, build_collision_scene_graph=False)
    assert robot.validate(), robot.errors
    return robot


def other_platform():
    """Another geometry than the paper's: hinges turned and spread unevenly, plates not at z = 0, a
    longer stroke; nothing of the paper's symmetry for the description to lean on."""
    platform = paper_platform()
    turn = Rotation.from_euler("z", 0.4).as_matrix()
    base = (turn @ (platform.base_points * [1.3, 1.1, 1.0]).T).T + [0.02, -0.01, 0.05]
    top = platform.platform_points * [0.9, 1.2, 1.0] + [0.0, 0.005, -0.01]
    return platform.replace(
        base_points=base,
        platform_points=top,
        home_position=np.array([0.02, -0.01, 0.45]),
        min_leg_length=0.25,
        max_leg_length=0.55,
    )


def poses(platform):
    """The home pose and moves a platform makes: translations of centimetres, turns of up to 25 deg
    about mixed axes, and random ones of that size."""
    home = platform.home_position
    fixed = [
        (home, np.eye(3)),
        (home + [0.03, 0.0, 0.0], np.eye(3)),
        (home + [0.0, -0.02, 0.04], np.eye(3)),
        (home, Rotation.from_euler("z", 25, degrees=True).as_matrix()),
        (home + [0.01, 0.02, -0.03], Rotation.from_euler("xyz", [12, -9, 20], degrees=True).as_matrix()),
        (home + [-0.02, 0.01, 0.02], Rotation.from_rotvec([0.2, 0.25, -0.3]).as_matrix()),
    ]
    rng = np.random.default_rng(7)
    random = [
        (home + rng.uniform(-0.03, 0.03, 3), Rotation.from_rotvec(rng.uniform(-0.25, 0.25, 3)).as_matrix())
        for _ in range(6)
    ]
    return fixed + random


PLATFORMS = {"paper": paper_platform, "other": other_platform}


@pytest.fixture(scope="module", params=sorted(PLATFORMS))
def described(request):
    platform = PLATFORMS[request.param]()
    return platform, parse(urdf.robot_description(platform))


def test_the_tree_has_the_documented_joints_and_one_root(described):
    platform, robot = described
    assert robot.base_link == "base"
    assert set(robot.actuated_joint_names) == set(urdf.JOINT_NAMES) and len(urdf.JOINT_NAMES) == 24
    joints = robot.joint_map
    for i in range(1, 7):
        assert joints[f"leg_{i}"].type == "prismatic"
        assert joints[f"leg_{i}"].parent == f"leg_{i}_cylinder" and joints[f"leg_{i}"].child == f"leg_{i}_piston"
        assert joints[f"leg_{i}_universal_x"].parent == "base"
        limit = joints[f"leg_{i}"].limit
        assert (limit.lower, limit.upper) == (platform.min_leg_length, platform.max_leg_length)
    assert [joints[name].type for name in urdf.PLATFORM_JOINTS] == ["prismatic"] * 3 + ["continuous"] * 3
    assert joints["platform_roll"].child == "platform"
    inertial = robot.link_map["platform"].inertial
    assert inertial.mass == platform.platform_mass
    np.testing.assert_array_equal(inertial.inertia, platform.platform_inertia)


def test_forward_kinematics_puts_every_hinge_where_the_model_does(described):
    platform, robot = described
    for position, rotation in poses(platform):
        legs = inverse_kinematics(platform, position, rotation)
        assert np.all((legs.lengths > platform.min_leg_length) & (legs.lengths < platform.max_leg_length))
        names, values = urdf.joint_positions(platform, position, rotation)
        assert len(names) == len(values) == 24
        robot.update_cfg(dict(zip(names, values)))
        top = robot.get_transform("platform", "base")
        np.testing.assert_allclose(top[:3, 3], position, rtol=0, atol=TOLERANCE_M)
        np.testing.assert_allclose(top[:3, :3], rotation, rtol=0, atol=TOLERANCE)
        np.testing.assert_array_equal(values[:6], legs.lengths)
        for k in range(6):
            i = k + 1
            a = robot.get_transform(f"leg_{i}_cylinder", "base")
            b = robot.get_transform(f"leg_{i}_piston", "base")
            # The cylinder turns about A_i; the piston's frame is B_i (model and platform link agree);
            # both point along the leg.
            np.testing.assert_allclose(a[:3, 3], platform.base_points[k], rtol=0, atol=TOLERANCE_M)
            np.testing.assert_allclose(b[:3, 3], position + legs.offsets[k], rtol=0, atol=TOLERANCE_M)
            hinge_on_platform = top[:3, :3] @ platform.platform_points[k] + top[:3, 3]
            np.testing.assert_allclose(b[:3, 3], hinge_on_platform, rtol=0, atol=TOLERANCE_M)
            np.testing.assert_allclose(a[:3, 2], legs.directions[k], rtol=0, atol=TOLERANCE)
            np.testing.assert_allclose(b[:3, :3], a[:3, :3], rtol=0, atol=TOLERANCE)


def test_hinge_and_plate_visuals_sit_at_the_hinges(described):
    platform, robot = described
    visuals = {link: {v.name: v for v in robot.link_map[link].visuals} for link in ("base", "platform")}
    for link, points in (("base", platform.base_points), ("platform", platform.platform_points)):
        plate = visuals[link][f"{link}_plate"]
        centre = plate.origin[:3, 3]
        radii = np.hypot(points[:, 0] - centre[0], points[:, 1] - centre[1])
        assert np.all(radii < plate.geometry.cylinder.radius)
        for k, point in enumerate(points):
            sphere = visuals[link][f"hinge_{'A' if link == 'base' else 'B'}{k + 1}"]
            np.testing.assert_allclose(sphere.origin[:3, 3], point, rtol=0, atol=TOLERANCE_M)
        # The hinges are on the face of the plate towards the legs: the base plate below them, the
        # platform plate above.
        face = centre[2] + (1 if link == "base" else -1) * plate.geometry.cylinder.length / 2
        np.testing.assert_allclose(face, points[:, 2].mean(), rtol=0, atol=TOLERANCE_M)


def test_every_visual_has_a_coloured_material(described):
    _, robot = described
    colours = {m.name: m.color.rgba for m in robot.robot.materials}
    assert all(len(rgba) == 4 and 0 < rgba[3] <= 1 for rgba in colours.values())
    for link in robot.robot.links:
        for visual in link.visuals:
            assert visual.material is not None and visual.material.name in colours, (link.name, visual.name)


def test_joint_velocities_are_the_rates_of_the_joint_positions(described):
    platform, _ = described
    rng = np.random.default_rng(3)
    for position, rotation in poses(platform)[1:]:
        velocity, angular_velocity = rng.uniform(-0.2, 0.2, 3), rng.uniform(-1.0, 1.0, 3)
        h = 1e-6
        ahead = urdf.joint_positions(
            platform, position + velocity * h, Rotation.from_rotvec(angular_velocity * h).as_matrix() @ rotation
        )[1]
        behind = urdf.joint_positions(
            platform, position - velocity * h, Rotation.from_rotvec(-angular_velocity * h).as_matrix() @ rotation
        )[1]
        names, rates = urdf.joint_velocities(platform, position, rotation, velocity, angular_velocity)
        assert names == urdf.JOINT_NAMES
        np.testing.assert_allclose(rates, (ahead - behind) / (2 * h), rtol=0, atol=1e-7)
        both = urdf.joint_state(platform, position, rotation, velocity, angular_velocity)
        np.testing.assert_array_equal(both[1], urdf.joint_positions(platform, position, rotation)[1])
        np.testing.assert_array_equal(both[2], rates)


def test_frame_names_follow_the_simulator_parameters():
    platform = paper_platform()
    robot = parse(urdf.robot_description(platform, base_frame="stewart_base", platform_frame="stewart_top"))
    assert robot.base_link == "stewart_base"
    assert robot.joint_map["platform_roll"].child == "stewart_top"
    names, values = urdf.joint_positions(platform, platform.home_position, np.eye(3))
    robot.update_cfg(dict(zip(names, values)))
    np.testing.assert_allclose(
        robot.get_transform("stewart_top", "stewart_base")[:3, 3], platform.home_position, rtol=0, atol=TOLERANCE_M
    )


def test_stewart_ros_urdf_prints_the_description_of_a_platform_file(tmp_path, capsys):
    from stewart_ros.apps import cli
    from stewart_ros.model.platform import default_platform_path

    assert cli.main(["urdf"]) == 0
    assert capsys.readouterr().out == urdf.robot_description(paper_platform())
    out = tmp_path / "stewart.urdf"
    assert cli.main(["urdf", "--params", str(default_platform_path()), "-o", str(out), "--base-frame", "world"]) == 0
    assert yourdfpy.URDF.load(str(out), load_meshes=False).base_link == "world"
