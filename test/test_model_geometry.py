"""The symmetric-layout generator (stewart_ros.model.geometry, `stewart-ros geometry`): checked against
the paper's platform file (data written from the paper, not by the generator), the layout's own
invariants (every hinge on its circle, three-fold symmetry, the pairs' angles) and
the validation of the home pose."""

import math

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from stewart_ros.apps import cli
from stewart_ros.model import geometry
from stewart_ros.model.platform import PlatformError, load_platform, paper_platform

TOLERANCE_M = 1e-9


def paper_layout() -> geometry.SymmetricLayout:
    """The paper's numbers: A_1 = (45, -167.94, 30.25) mm, B_3 = (-100, -26.79, -36.5) mm, pairs
    +-15 degrees: circles of 45 / sin 15 deg and 100 / cos 15 deg."""
    a = math.radians(15.0)
    return geometry.SymmetricLayout(
        base_radius=0.045 / math.sin(a),
        platform_radius=0.100 / math.cos(a),
        base_angle=a,
        platform_angle=a,
        base_z=0.03025,
        platform_z=-0.0365,
    )


def test_the_papers_platform_comes_back_from_its_own_parameters():
    base, top = geometry.hinge_points(paper_layout())
    paper = paper_platform()
    np.testing.assert_allclose(base, paper.base_points, rtol=0, atol=TOLERANCE_M)
    np.testing.assert_allclose(top, paper.platform_points, rtol=0, atol=TOLERANCE_M)
    generated = geometry.symmetric_platform(paper_layout(), paper, home_height=0.3825)
    np.testing.assert_allclose(generated.home_position, paper.home_position, rtol=0, atol=TOLERANCE_M)


@pytest.mark.parametrize("base_deg, platform_deg", [(15.0, 15.0), (5.0, 20.0), (25.0, 1.0)])
def test_every_layout_is_three_fold_symmetric_on_its_circles(base_deg, platform_deg):
    layout = geometry.SymmetricLayout(0.2, 0.12, math.radians(base_deg), math.radians(platform_deg), 0.01, -0.02)
    base, top = geometry.hinge_points(layout)
    np.testing.assert_allclose(np.hypot(base[:, 0], base[:, 1]), 0.2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.hypot(top[:, 0], top[:, 1]), 0.12, rtol=0, atol=1e-12)
    assert np.all(base[:, 2] == 0.01) and np.all(top[:, 2] == -0.02)
    turn = Rotation.from_euler("z", 120, degrees=True).as_matrix()
    for points in (base, top):  # a turn of 120 degrees maps leg i to leg i + 2
        turned = points @ turn.T
        np.testing.assert_allclose(turned[[0, 1, 2, 3, 4, 5]], points[[4, 5, 0, 1, 2, 3]], rtol=0, atol=1e-12)
    # The two base hinges of a pair are 2a apart as seen from the centre, the platform's pair (B_6, B_1) 2b.
    angle = lambda p, q: math.acos(np.dot(p[:2], q[:2]) / np.linalg.norm(p[:2]) / np.linalg.norm(q[:2]))  # noqa: E731
    assert angle(base[0], base[1]) == pytest.approx(2 * math.radians(base_deg), abs=1e-12)
    assert angle(top[5], top[0]) == pytest.approx(2 * math.radians(platform_deg), abs=1e-12)


def test_layout_of_reads_back_the_layout():
    layout = geometry.layout_of(paper_platform())
    expected = paper_layout()
    for field in ("base_radius", "platform_radius", "base_angle", "platform_angle", "base_z", "platform_z"):
        assert getattr(layout, field) == pytest.approx(getattr(expected, field), abs=1e-9), field
    other = paper_platform().replace(base_points=paper_platform().base_points[[1, 0, 2, 3, 4, 5]])
    with pytest.raises(ValueError, match="do not follow"):
        geometry.layout_of(other)


def test_a_home_pose_outside_the_stroke_is_refused_naming_the_leg():
    with pytest.raises(PlatformError, match="home_position: leg 1 .* outside the stroke"):
        geometry.symmetric_platform(paper_layout(), paper_platform(), home_height=0.6)


def test_a_singular_home_pose_is_refused():
    # a + b = 60 degrees: each leg lies in the plane of its neighbours' (the classic architecture
    # singularity of the 6-6 layout), for any height.
    layout = geometry.SymmetricLayout(0.17, 0.10, math.radians(20.0), math.radians(40.0), 0.03, -0.036)
    with pytest.raises(PlatformError, match="singular"):
        geometry.symmetric_platform(layout, paper_platform())


def test_the_command_writes_a_file_the_nodes_read(tmp_path, capsys):
    out = tmp_path / "platform.yaml"
    assert cli.main(["geometry", "-o", str(out)]) == 0
    written, paper = load_platform(out), paper_platform()
    for name in paper.__dataclass_fields__:
        np.testing.assert_allclose(
            np.asarray(getattr(written, name), dtype=float),
            np.asarray(getattr(paper, name), dtype=float),
            rtol=0,
            atol=TOLERANCE_M,
            err_msg=name,
        )
    assert cli.main(["geometry", "-o", str(tmp_path / "heavy.yaml"), "--cylinder-mass", "2.5", "--height", "0.40"]) == 0
    heavy = load_platform(tmp_path / "heavy.yaml")
    assert heavy.cylinder_mass == 2.5 and heavy.home_position[2] == 0.40
    # A payload in the --params file comes through.
    document = yaml.safe_load(out.read_text())
    document["platform"]["payload"] = {"mass": 2.0, "com": [0.0, 0.0, 0.05]}
    (tmp_path / "loaded.yaml").write_text(yaml.safe_dump(document))
    assert cli.main(["geometry", "--params", str(tmp_path / "loaded.yaml"), "-o", str(tmp_path / "again.yaml")]) == 0
    again = load_platform(tmp_path / "again.yaml")
    assert again.payload_mass == 2.0 and again.payload_com.tolist() == [0.0, 0.0, 0.05]


def test_the_command_refuses_a_singular_layout_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "singular.yaml"
    assert cli.main(["geometry", "-o", str(out), "--base-angle", "15", "--platform-angle", "45"]) == 2
    assert "singular" in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == []
