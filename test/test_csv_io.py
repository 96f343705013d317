"""Unit tests of the CSV contract (stewart_ros.csv_io) and of the force interpolation the
forward command puts between force samples (stewart_ros.model.integrators.interpolated_forces).

The offline tools promise that a file they write reads back to the same float64 values, that
extra columns are ignored, that a quaternion a little off unit norm is normalised while one far
off is refused, and that a failed write leaves any existing output untouched.
"""

import math
import os
import stat

import numpy as np
import pytest

from stewart_ros import csv_io
from stewart_ros.model.integrators import INTERPOLATIONS, interpolated_forces
from stewart_ros.model.rotations import exp_so3, matrix_to_quaternion
from stewart_ros.model.trajectories import TrajectorySample

# Values whose shortest decimal form is long or unusual: a write/read cycle must keep every bit.
AWKWARD = [
    0.1,
    1.0 / 3.0,
    -0.0,
    5e-324,
    2.2250738585072014e-308,
    1.7976931348623157e308,
    -1e-300,
    math.pi,
    123456789.12345679,
    -2.5e-17,
]


def _bits(array):
    return np.asarray(array, dtype=np.float64).view(np.int64)


def _tmp_files(folder):
    return [p.name for p in folder.iterdir() if p.name.startswith(".") and p.name.endswith(".tmp")]


# --- write / read ---------------------------------------------------------------------------


def test_write_read_round_trip_is_bit_exact(tmp_path):
    n = len(AWKWARD)
    columns = {
        "t": np.arange(n) * 0.1,  # 0.30000000000000004 and friends
        "a": np.array(AWKWARD),
        "b": np.array(AWKWARD[::-1]),
    }
    path = tmp_path / "values.csv"
    csv_io.write_columns(path, columns)
    back = csv_io.read_columns(path, ["t", "a", "b"])
    for name, values in columns.items():
        # Bit patterns, so -0.0 vs 0.0 and the last ulp both count.
        np.testing.assert_array_equal(_bits(back[name]), _bits(values), err_msg=name)
    assert path.read_text().splitlines()[0] == "t,a,b"
    assert _tmp_files(tmp_path) == []


def test_trajectory_round_trip(tmp_path):
    times = np.array([0.0, 0.25, 0.5, 1.0])
    rng = np.random.default_rng(7)
    rotation = exp_so3(rng.normal(size=(4, 3)))
    sample = TrajectorySample(rng.normal(size=(4, 3)), rotation, *(rng.normal(size=(4, 3)) for _ in range(4)))
    path = tmp_path / "traj.csv"
    csv_io.write_columns(path, csv_io.trajectory_columns(times, sample))
    assert path.read_text().splitlines()[0] == ",".join(csv_io.TRAJECTORY_COLUMNS)
    back_times, back = csv_io.read_trajectory(path)
    np.testing.assert_array_equal(back_times, times)
    for name in ("position", "velocity", "angular_velocity", "acceleration", "angular_acceleration"):
        np.testing.assert_array_equal(getattr(back, name), getattr(sample, name), err_msg=name)
    # The rotation goes through a quaternion: equal to rounding.
    np.testing.assert_allclose(back.rotation, rotation, rtol=0, atol=1e-15)


def test_force_round_trip(tmp_path):
    times = np.array([0.0, 0.001, 0.002])
    forces = np.arange(18.0).reshape(3, 6) / 7.0
    path = tmp_path / "forces.csv"
    csv_io.write_columns(path, csv_io.force_columns(times, forces))
    assert path.read_text().splitlines()[0] == "t,f1,f2,f3,f4,f5,f6"
    back_times, back = csv_io.read_forces(path)
    np.testing.assert_array_equal(back_times, times)
    np.testing.assert_array_equal(back, forces)


def test_extra_columns_and_order_are_ignored(tmp_path):
    # Extra columns anywhere (even non-numeric ones), required columns in any order, spaces around.
    path = tmp_path / "forces.csv"
    path.write_text(
        "note, f6 ,f5,f4,f3,f2,f1,t,l1\nstart,6,5,4,3,2,1,0.0,0.33\nnot a number,16,15,14,13,12,11, 0.5 ,whatever\n"
    )
    times, forces = csv_io.read_forces(path)
    np.testing.assert_array_equal(times, [0.0, 0.5])
    np.testing.assert_array_equal(forces, [[1, 2, 3, 4, 5, 6], [11, 12, 13, 14, 15, 16]])


def test_duplicated_required_column_is_refused(tmp_path):
    path = tmp_path / "forces.csv"
    path.write_text("t,f1,f2,f3,f4,f5,f6,f1\n0,1,2,3,4,5,6,7\n")
    with pytest.raises(csv_io.CsvError, match=r"line 1: duplicated column\(s\) f1"):
        csv_io.read_forces(path)


def test_time_error_names_the_offending_line(tmp_path):
    path = tmp_path / "forces.csv"
    path.write_text("t,f1,f2,f3,f4,f5,f6\n" + "".join(f"{t},0,0,0,0,0,0\n" for t in (0.0, 0.1, 0.2, 0.15, 0.3)))
    # Rows are lines 2..6; the time that goes back (0.15) is on line 5.
    with pytest.raises(csv_io.CsvError, match=r"line 5, column t: time must strictly increase"):
        csv_io.read_forces(path)


def test_write_creates_the_folder(tmp_path):
    path = tmp_path / "a" / "b" / "forces.csv"
    csv_io.write_columns(path, csv_io.force_columns(np.array([0.0]), np.zeros((1, 6))))
    assert csv_io.read_forces(path)[1].shape == (1, 6)


def test_failed_write_keeps_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "forces.csv"
    path.write_text("precious\n")

    def fail(*args):
        raise OSError("disk full")

    monkeypatch.setattr(csv_io.os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        csv_io.write_columns(path, csv_io.force_columns(np.array([0.0]), np.zeros((1, 6))))
    assert path.read_text() == "precious\n"
    assert _tmp_files(tmp_path) == []


def test_written_file_permissions_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        path = tmp_path / "forces.csv"
        csv_io.write_columns(path, csv_io.force_columns(np.array([0.0]), np.zeros((1, 6))))
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


# --- quaternion norm ------------------------------------------------------------------------


def _write_one_pose(path, quaternion):
    columns = {name: np.zeros(1) for name in csv_io.TRAJECTORY_COLUMNS}
    for name, value in zip(("qw", "qx", "qy", "qz"), quaternion):
        columns[name] = np.array([value])
    csv_io.write_columns(path, columns)


@pytest.mark.parametrize("scale", [1 - 0.9e-6, 1 + 0.5e-6, 1 + 0.99 * csv_io.QUATERNION_NORM_TOLERANCE])
def test_quaternion_close_to_unit_is_normalised(tmp_path, scale):
    rotation = exp_so3(np.array([0.3, -0.2, 0.5]))
    quaternion = matrix_to_quaternion(rotation) * scale
    _write_one_pose(tmp_path / "traj.csv", quaternion)
    _, sample = csv_io.read_trajectory(tmp_path / "traj.csv")
    # Normalised: an orthonormal matrix, the rotation of the unit quaternion.
    np.testing.assert_allclose(sample.rotation[0] @ sample.rotation[0].T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(sample.rotation[0], rotation, atol=1e-15)


@pytest.mark.parametrize("scale", [1 + 2 * csv_io.QUATERNION_NORM_TOLERANCE, 1 - 1e-5, 0.5, 2.0, 0.0])
def test_quaternion_far_from_unit_is_refused(tmp_path, scale):
    quaternion = matrix_to_quaternion(exp_so3(np.array([0.3, -0.2, 0.5]))) * scale
    path = tmp_path / "traj.csv"
    _write_one_pose(path, quaternion)
    with pytest.raises(csv_io.CsvError, match=r"traj\.csv: line 2, columns qw\.\.qz: quaternion norm"):
        csv_io.read_trajectory(path)


# --- interpolated_forces --------------------------------------------------------------------

TIMES = np.array([0.0, 0.001, 0.003, 0.004, 0.0065, 0.008])  # deliberately not uniform
FORCES = np.column_stack([np.sin(100 * TIMES + k) + k for k in range(6)])


def test_zero_order_hold_holds_the_previous_sample():
    f = interpolated_forces(TIMES, FORCES, "zoh")
    for k, t in enumerate(TIMES):
        np.testing.assert_array_equal(f(t), FORCES[k])  # at a sample: that sample
    for k in range(len(TIMES) - 1):
        for fraction in (1e-6, 0.5, 1 - 1e-6):
            t = TIMES[k] + fraction * (TIMES[k + 1] - TIMES[k])
            np.testing.assert_array_equal(f(t), FORCES[k])  # between: the previous one
    np.testing.assert_array_equal(f(-1.0), FORCES[0])
    np.testing.assert_array_equal(f(TIMES[-1] + 1.0), FORCES[-1])


def test_linear_interpolation():
    f = interpolated_forces(TIMES, FORCES, "linear")
    for k, t in enumerate(TIMES):
        np.testing.assert_array_equal(f(t), FORCES[k])
    for k in range(len(TIMES) - 1):
        t = 0.25 * TIMES[k] + 0.75 * TIMES[k + 1]
        np.testing.assert_allclose(f(t), 0.25 * FORCES[k] + 0.75 * FORCES[k + 1], rtol=1e-14)
    np.testing.assert_array_equal(f(-1.0), FORCES[0])
    np.testing.assert_array_equal(f(TIMES[-1] + 1.0), FORCES[-1])


def _cubic(t):
    t = np.asarray(t, dtype=float)[..., None]
    k = np.arange(6)
    return (k + 1.0) - 2e3 * t + (k - 2.5) * 4e5 * t**2 + (1.0 + k) * 3e7 * t**3


def test_cubic_reproduces_a_cubic_polynomial_exactly():
    f = interpolated_forces(TIMES, _cubic(TIMES), "cubic")
    between = np.linspace(TIMES[0], TIMES[-1], 97)
    for t in np.concatenate([TIMES, between]):
        np.testing.assert_allclose(f(t), _cubic(t), rtol=1e-12, atol=1e-12, err_msg=f"t = {t}")


def test_cubic_passes_through_the_samples_and_holds_the_ends():
    f = interpolated_forces(TIMES, FORCES, "cubic")
    for k, t in enumerate(TIMES):
        np.testing.assert_allclose(f(t), FORCES[k], rtol=0, atol=1e-13)
    np.testing.assert_allclose(f(-1.0), FORCES[0], rtol=0, atol=1e-13)
    np.testing.assert_allclose(f(TIMES[0] - 1e-4), FORCES[0], rtol=0, atol=1e-13)
    np.testing.assert_allclose(f(TIMES[-1] + 1.0), FORCES[-1], rtol=0, atol=1e-13)


@pytest.mark.parametrize("kind", INTERPOLATIONS)
def test_every_kind_returns_six_forces_for_a_time(kind):
    f = interpolated_forces(TIMES, FORCES, kind)
    assert np.shape(f(0.002)) == (6,)


@pytest.mark.parametrize("kind", INTERPOLATIONS)
def test_a_single_sample_is_held(kind):
    f = interpolated_forces(TIMES[:1], FORCES[:1], kind)
    for t in (-1.0, 0.0, 0.5):
        np.testing.assert_array_equal(f(t), FORCES[0])


@pytest.mark.parametrize("kind", ("cubic", "linear"))
def test_two_and_three_samples_interpolate(kind):
    # Too few samples for a not-a-knot spline: still through the samples.
    for n in (2, 3):
        f = interpolated_forces(TIMES[:n], FORCES[:n], kind)
        for k in range(n):
            np.testing.assert_allclose(f(TIMES[k]), FORCES[k], rtol=0, atol=1e-13)


def test_interpolation_arguments_are_checked():
    with pytest.raises(ValueError, match="unknown interpolation"):
        interpolated_forces(TIMES, FORCES, "quadratic")
    with pytest.raises(ValueError, match="expected times"):
        interpolated_forces(TIMES, FORCES[:, :5])
    with pytest.raises(ValueError, match="strictly increase"):
        interpolated_forces(TIMES[::-1], FORCES)


def test_trailing_blank_lines_are_not_rows(tmp_path):
    path = tmp_path / "forces.csv"
    path.write_text("t,f1,f2,f3,f4,f5,f6\n0,1,1,1,1,1,1\n\n\n")
    times, forces = csv_io.read_forces(path)
    assert times.tolist() == [0.0] and forces.shape == (1, 6)


def test_byte_order_mark_is_not_part_of_the_header(tmp_path):
    path = tmp_path / "forces.csv"
    path.write_bytes(b"\xef\xbb\xbft,f1,f2,f3,f4,f5,f6\n0,1,2,3,4,5,6\n")
    _, forces = csv_io.read_forces(path)
    assert forces.tolist() == [[1, 2, 3, 4, 5, 6]]
