"""The platform description (stewart_ros.model.platform): the paper's Table 1 in SI units, the hinge
geometry, and validation errors that name the field (and the file)."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose

from stewart_ros.model.platform import PlatformError, load_platform, paper_platform, platform_from_dict

CONFIG = Path(__file__).resolve().parent.parent / "config" / "paper_platform.yaml"


@pytest.fixture(scope="module")
def platform():
    return load_platform(CONFIG)


def test_paper_yaml_holds_table_1_in_si_units(platform):
    # Jing & Li (2022), Table 1 and appendix: kg, mm, kg*mm^2, mm/s^2 converted to kg, m, kg*m^2, m/s^2.
    assert platform.platform_mass == pytest.approx(0.815)
    assert platform.cylinder_mass == pytest.approx(0.88)
    assert platform.piston_mass == pytest.approx(0.14)
    assert platform.cylinder_com_distance == pytest.approx(90e-3)
    assert platform.piston_com_distance == pytest.approx(111e-3)
    assert platform.leg_transverse_inertia == pytest.approx(3786e-6)
    assert_allclose(platform.platform_inertia, np.diag([4038e-6, 4038e-6, 8076e-6]), rtol=1e-12, atol=0)
    assert_allclose(platform.gravity, [0, 0, -9806e-3], rtol=1e-12)
    assert_allclose(platform.home_position, [0, 0, 0.3825], rtol=1e-12)  # the paper's z0 = 382.5 mm
    # The appendix's B_i (mm), with B2's dropped digit restored (-73.20508076, see the next test).
    B_mm = [
        [73.20508076, -73.20508076, -36.5],
        [-73.20508076, -73.20508076, -36.5],
        [-100, -26.79491924, -36.5],
        [-26.79491924, 100, -36.5],
        [26.79491924, 100, -36.5],
        [100, -26.79491924, -36.5],
    ]
    assert_allclose(platform.platform_points, np.array(B_mm) * 1e-3, rtol=0, atol=1e-14)
    assert paper_platform().platform_mass == platform.platform_mass  # the packaged copy is this file


def test_platform_hinges_lie_on_one_circle(platform):
    B = platform.platform_points
    assert np.ptp(B[:, 2]) == 0  # one plane
    radii = np.linalg.norm(B[:, :2] - B[:, :2].mean(axis=0), axis=1)
    assert np.ptp(radii) <= 1e-9
    assert_allclose(radii[0], 0.10353, atol=1e-5)  # 100 / cos(15 deg) mm
    # The printed B2 x = -73.0508076 mm would be off the circle by 0.15 mm.
    printed = np.array([-73.0508076, -73.20508076]) * 1e-3
    assert abs(np.linalg.norm(printed) - radii[0]) > 1e-4
    A = platform.base_points
    base_radii = np.linalg.norm(A[:, :2] - A[:, :2].mean(axis=0), axis=1)
    assert np.ptp(base_radii) <= 1e-9 and np.ptp(A[:, 2]) == 0


def test_home_leg_lengths_are_inside_the_stroke(platform):
    lengths = np.linalg.norm(platform.home_position + platform.platform_points - platform.base_points, axis=1)
    assert np.all(platform.min_leg_length < lengths) and np.all(lengths < platform.max_leg_length)
    assert_allclose(lengths, lengths[0], rtol=1e-10)  # three-fold symmetric: all equal at home


# -- validation ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def document():
    return yaml.safe_load(CONFIG.read_text())


def mutated(document, change):
    data = copy.deepcopy(document)
    change(data["platform"])
    return data


def set_field(name, value):
    def change(fields):
        fields[name] = value

    return change


def set_point(name, index, value):
    def change(fields):
        fields[name][index] = value

    return change


def line_of_points(fields):
    fields["base_points"] = [[0.01 * k, 0.02 * k, 0.03] for k in range(6)]


def drop(name):
    def change(fields):
        del fields[name]

    return change


CASES = {
    "nan mass": (set_field("platform_mass", float("nan")), "platform_mass"),
    "inf in a hinge": (set_point("base_points", 2, [0.1, float("inf"), 0.03]), "base_points"),
    "zero mass": (set_field("piston_mass", 0.0), "piston_mass"),
    "negative mass": (set_field("cylinder_mass", -0.88), "cylinder_mass"),
    "non-symmetric inertia": (
        set_field("platform_inertia", [[4e-3, 1e-3, 0], [0, 4e-3, 0], [0, 0, 8e-3]]),
        "platform_inertia",
    ),
    "indefinite inertia": (
        set_field("platform_inertia", [[4e-3, 0, 0], [0, -4e-3, 0], [0, 0, 8e-3]]),
        "platform_inertia",
    ),
    "coincident hinges": (set_point("platform_points", 1, [0.07320508076, -0.07320508076, -0.0365]), "platform_points"),
    "collinear hinges": (line_of_points, "base_points"),
    "c1 beyond min length": (set_field("min_leg_length", 0.05), "cylinder_com_distance"),
    "c2 beyond min length": (set_field("min_leg_length", 0.1), "piston_com_distance"),
    "min equal to max": (set_field("min_leg_length", 0.42), "min_leg_length"),
    "min above max": (set_field("max_leg_length", 0.2), "max_leg_length"),
    "missing field": (drop("piston_mass"), "piston_mass"),
    "unknown field": (set_field("colour", "blue"), "colour"),
    "string for a number": (set_field("platform_mass", "heavy"), "platform_mass"),
    "bool for a number": (set_field("max_force", True), "max_force"),
    "wrong shape": (set_field("gravity", [0.0, -9.806]), "gravity"),
    "text in an array": (set_point("platform_points", 0, ["x", 0.0, 0.0]), "platform_points"),
    "negative payload mass": (set_field("payload", {"mass": -1.0}), "payload.mass"),
    "payload com of two values": (set_field("payload", {"mass": 1.0, "com": [0.0, 0.1]}), "payload.com"),
    "non-symmetric payload inertia": (
        set_field("payload", {"mass": 1.0, "inertia": [[1e-3, 1e-4, 0], [0, 1e-3, 0], [0, 0, 1e-3]]}),
        "payload.inertia",
    ),
    "indefinite payload inertia": (
        set_field("payload", {"mass": 1.0, "inertia": [[1e-3, 0, 0], [0, -1e-3, 0], [0, 0, 1e-3]]}),
        "payload.inertia",
    ),
    "payload inertia with no mass": (
        set_field("payload", {"inertia": [[1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 1e-3]]}),
        "payload.inertia",
    ),
    "unknown payload key": (set_field("payload", {"mass": 1.0, "colour": "red"}), "colour"),
    "payload not a mapping": (set_field("payload", [1.0, 0.0]), "payload"),
}


@pytest.mark.parametrize("case", CASES)
def test_invalid_platform_file_raises_naming_the_field_and_the_file(case, document, tmp_path):
    change, field = CASES[case]
    path = tmp_path / "platform.yaml"
    path.write_text(yaml.safe_dump(mutated(document, change)))
    with pytest.raises(PlatformError) as error:
        load_platform(path)
    message = str(error.value)
    assert field in message
    assert str(path) in message
    # The dict entry point names the field too.
    with pytest.raises(PlatformError, match=field):
        platform_from_dict(mutated(document, change)["platform"])


def test_unmodified_copy_loads(document, tmp_path):
    path = tmp_path / "platform.yaml"
    path.write_text(yaml.safe_dump(document))
    assert load_platform(path).platform_mass == 0.815


def test_bad_yaml_names_the_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("platform: [unclosed\n  base_points: {\n")
    with pytest.raises(PlatformError, match="broken.yaml"):
        load_platform(path)


def test_missing_top_level_key_names_the_file(tmp_path):
    path = tmp_path / "other.yaml"
    path.write_text("robot: {}\n")
    with pytest.raises(PlatformError, match=r"other\.yaml.*platform"):
        load_platform(path)


def test_missing_file_names_the_file(tmp_path):
    path = tmp_path / "nowhere.yaml"
    with pytest.raises(PlatformError, match="nowhere.yaml"):
        load_platform(path)


def test_replace_validates_again(platform):
    with pytest.raises(PlatformError, match="platform_mass"):
        platform.replace(platform_mass=-1.0)
    lighter = platform.replace(platform_mass=0.5)
    assert lighter.platform_mass == 0.5 and platform.platform_mass == 0.815


def test_a_payload_is_read_and_combined_with_the_platform_about_the_frame_origin(document):
    fields = copy.deepcopy(document["platform"])
    fields["payload"] = {"mass": 2.0, "com": [0.0, 0.1, 0.2], "inertia": [[1e-3, 0, 0], [0, 2e-3, 0], [0, 0, 3e-3]]}
    loaded = platform_from_dict(fields)
    assert loaded.payload_mass == 2.0
    assert_allclose(loaded.payload_com, [0.0, 0.1, 0.2], rtol=0, atol=0)
    assert loaded.rigid_mass == pytest.approx(2.815, rel=1e-15)
    assert_allclose(loaded.rigid_mass_moment, [0.0, 0.2, 0.4], rtol=1e-15)
    # By hand, parallel axes: 2 kg at (0, 0.1, 0.2) m adds m (y^2 + z^2) = 0.1 to I_xx, m (x^2 + z^2)
    # = 0.08 to I_yy, m (x^2 + y^2) = 0.02 to I_zz, and -m y z = -0.04 to I_yz.
    expected = np.array(
        [[4.038e-3 + 1e-3 + 0.1, 0, 0], [0, 4.038e-3 + 2e-3 + 0.08, -0.04], [0, -0.04, 8.076e-3 + 3e-3 + 0.02]]
    )
    assert_allclose(loaded.rigid_inertia, expected, rtol=1e-14, atol=1e-17)
    # Without the key, there is no payload.
    assert paper_platform().payload_mass == 0.0 and not np.any(paper_platform().rigid_mass_moment)
