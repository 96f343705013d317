"""End-to-end tests of the offline command line, ``stewart-ros inverse | forward | paper``.

The round trip is the paper's Section IV example (rise 30 mm and turn 10 degrees in 1 s): its
inverse-dynamics forces, written to a file and integrated forward from the trajectory's first row,
must give the trajectory back. Bad input must fail with exit code 2, a message that says where the
problem is, and no output (not even a half-written or temporary file, and never a clobbered one).

Most runs call ``stewart_ros.apps.cli.main`` in-process (the model's compiled kernels are then loaded
once); a few run the installed console script to check the real process: exit status, streams.
"""

import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

from stewart_ros import csv_io
from stewart_ros.apps import cli
from stewart_ros.model.dynamics import inverse_dynamics
from stewart_ros.model.kinematics import leg_lengths
from stewart_ros.model.platform import default_platform_path, paper_platform
from stewart_ros.model.rotations import rotation_angle_between
from stewart_ros.model.trajectories import PaperSectionIV

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _console_script() -> list[str]:
    exe = pathlib.Path(sys.executable).parent / "stewart-ros"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "stewart_ros.apps.cli"]


def run_script(*args, cwd=None, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run(
        _console_script() + [str(a) for a in args],
        cwd=cwd,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        timeout=timeout,
    )


def run_main(capsys, *args):
    """cli.main in-process: (exit code, stdout, stderr)."""
    capsys.readouterr()
    try:
        code = cli.main([str(a) for a in args])
    except SystemExit as exit_:  # argparse
        code = exit_.code
    out, err = capsys.readouterr()
    return code, out, err


def temporaries(folder: pathlib.Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and p.name.endswith(".tmp"))


@pytest.fixture(scope="module")
def platform():
    return paper_platform()


@pytest.fixture(scope="module")
def section4(platform, tmp_path_factory):
    """The Section IV trajectory sampled every 1 ms over 1 s, written to traj.csv, and its
    inverse-dynamics forces written by ``stewart-ros inverse`` to forces.csv."""
    folder = tmp_path_factory.mktemp("section4")
    times = np.round(np.arange(0.0, 1.0 + 0.5e-3, 1e-3), 12)
    sample = PaperSectionIV(platform.home_position)(times)
    trajectory = folder / "traj.csv"
    csv_io.write_columns(trajectory, csv_io.trajectory_columns(times, sample))
    forces = folder / "forces.csv"
    assert cli.main(["inverse", str(trajectory), "-o", str(forces)]) == 0
    return {"folder": folder, "times": times, "sample": sample, "trajectory": trajectory, "forces": forces}


@pytest.fixture(scope="module")
def round_trip_errors(section4):
    """Max position (mm) and orientation (deg) error of forward(inverse(trajectory)) against the
    trajectory, for the forward options of interest."""
    variants = {
        "cubic": [],
        "linear": ["--interp", "linear"],
        "paper-euler": ["--integrator", "paper-euler"],
    }
    errors = {}
    for name, options in variants.items():
        output = section4["folder"] / f"forward_{name}.csv"
        code = cli.main(
            ["forward", str(section4["forces"]), "-o", str(output), "--initial-state", str(section4["trajectory"])]
            + options
        )
        assert code == 0, name
        times, sample = csv_io.read_trajectory(output)
        np.testing.assert_array_equal(times, section4["times"])
        given = section4["sample"]
        errors[name] = (
            np.linalg.norm(sample.position - given.position, axis=1).max() * 1e3,
            np.degrees(rotation_angle_between(given.rotation, sample.rotation).max()),
        )
    print("round-trip errors (mm, deg):", errors)
    return errors


# --- help -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "command, expected",
    [
        ([], ["inverse", "forward", "paper", "CSV contract", ",".join(csv_io.FORCE_COLUMNS)]),
        (["inverse"], ["TRAJ.csv", "--output", "--params"]),
        (
            ["forward"],
            [
                "FORCES.csv",
                "--output",
                "--params",
                "--initial-state",
                "--integrator",
                "--dt",
                "--interp",
                "rk4",
                "semi-implicit",
                "paper-euler",
                "cubic",
                "linear",
                "zoh",
            ],
        ),
        (["paper"], ["--output", "--dt", "--params", "out/paper"]),
        (["inverse"], ["--allow-outside-stroke"]),
        (["platform"], ["--params", "--position", "--orientation", "forces that hold the platform at rest"]),
        ([], ["topic", "param", "service", "diagnostics", "without the ros2 CLI"]),
        (
            ["topic", "pub"],
            ["TOPIC", "TYPE", "VALUES", "--once", "--times", "--rate", "--wait-matching-subscriptions", "YAML"],
        ),
        (["param", "set"], ["NODE", "NAME", "VALUE", "YAML"]),
    ],
)
def test_help(command, expected):
    result = run_script(*command, "--help")
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    text = " ".join(result.stdout.split())  # argparse wraps lines
    for word in expected:
        assert word in text, f"{word!r} not in the help of {command}:\n{result.stdout}"


def test_no_command_is_a_usage_error():
    result = run_script()
    assert result.returncode == 2
    assert "usage:" in result.stderr


# --- inverse / forward ----------------------------------------------------------------------


def test_inverse_writes_the_inverse_dynamics_forces(section4, platform):
    header = section4["forces"].read_text().splitlines()[0].split(",")
    assert header == list(csv_io.FORCE_COLUMNS + csv_io.LENGTH_COLUMNS)
    times, forces = csv_io.read_forces(section4["forces"])
    np.testing.assert_array_equal(times, section4["times"])
    # The same samples, as read back from the trajectory file.
    _, sample = csv_io.read_trajectory(section4["trajectory"])
    np.testing.assert_allclose(forces, inverse_dynamics(platform, *sample), rtol=0, atol=1e-12)
    # And the analytic samples (the file's rotation went through a quaternion).
    np.testing.assert_allclose(forces, inverse_dynamics(platform, *section4["sample"]), rtol=0, atol=1e-12)
    lengths = csv_io.read_columns(section4["forces"], csv_io.LENGTH_COLUMNS)
    lengths = np.column_stack([lengths[name] for name in csv_io.LENGTH_COLUMNS])
    np.testing.assert_allclose(lengths, leg_lengths(platform, sample.position, sample.rotation), rtol=0, atol=1e-15)


def test_inverse_through_the_console_script(section4, tmp_path):
    output = tmp_path / "forces.csv"
    result = run_script("inverse", section4["trajectory"], "-o", output, "--params", default_platform_path())
    assert result.returncode == 0, result.stderr
    assert "1001 rows" in result.stdout
    assert output.read_bytes() == section4["forces"].read_bytes()


def test_round_trip_with_cubic_interpolation(round_trip_errors):
    position, orientation = round_trip_errors["cubic"]
    assert position < 1e-3 and orientation < 1e-3
    # Measured ~2.4e-8 mm and ~7e-8 deg (exact forces give ~2.35e-8 mm): keep a regression margin.
    assert position < 1e-6 and orientation < 1e-6


def test_round_trip_with_linear_interpolation_is_visibly_worse(round_trip_errors):
    position, orientation = round_trip_errors["linear"]
    assert position > 10 * round_trip_errors["cubic"][0]
    assert orientation > 10 * round_trip_errors["cubic"][1]
    assert 1e-4 < position < 1e-1  # measured ~2.8e-3 mm


def test_round_trip_with_the_paper_euler_scheme_drifts(round_trip_errors, section4):
    """The paper's explicit Euler scheme is first order: its drift comes from the integrator (far above
    what the force samples allow, the cubic round trip's) and halves with the step."""
    position, orientation = round_trip_errors["paper-euler"]
    assert position > 1e3 * round_trip_errors["cubic"][0] and orientation > 1e3 * round_trip_errors["cubic"][1]
    output = section4["folder"] / "forward_paper-euler_half_step.csv"
    code = cli.main(
        [
            "forward",
            str(section4["forces"]),
            "-o",
            str(output),
            "--initial-state",
            str(section4["trajectory"]),
            "--integrator",
            "paper-euler",
            "--dt",
            "0.0005",
        ]
    )
    assert code == 0
    _, sample = csv_io.read_trajectory(output)
    given = section4["sample"]
    half_position = np.linalg.norm(sample.position - given.position, axis=1).max() * 1e3
    half_orientation = np.degrees(rotation_angle_between(given.rotation, sample.rotation).max())
    # Global error C dt + O(dt^2): the ratio is 2 up to the O(dt) term, allowed 10 % here.
    for full, half in ((position, half_position), (orientation, half_orientation)):
        assert 1.8 <= full / half <= 2.2, (position, orientation, half_position, half_orientation)


def test_forward_default_starts_at_home_at_rest(section4, platform, tmp_path, capsys):
    output = tmp_path / "traj.csv"
    code, out, err = run_main(capsys, "forward", section4["forces"], "-o", output)
    assert code == 0, err
    assert "rk4" in out
    header = output.read_text().splitlines()[0].split(",")
    assert header == list(csv_io.TRAJECTORY_COLUMNS + csv_io.LENGTH_COLUMNS)
    times, sample = csv_io.read_trajectory(output)
    np.testing.assert_array_equal(times, section4["times"])
    np.testing.assert_array_equal(sample.position[0], platform.home_position)
    np.testing.assert_array_equal(sample.rotation[0], np.eye(3))
    np.testing.assert_array_equal(sample.velocity[0], np.zeros(3))
    np.testing.assert_array_equal(sample.angular_velocity[0], np.zeros(3))
    # Section IV starts at home at rest, so this is the round trip again.
    assert np.linalg.norm(sample.position - section4["sample"].position, axis=1).max() < 1e-9


# --- bad input ------------------------------------------------------------------------------

FORCE_HEADER = ",".join(csv_io.FORCE_COLUMNS)


def _force_rows(n=4):
    return [f"{k * 1e-3!r},1,2,3,4,5,6" for k in range(n)]


def _forces_file(folder, lines):
    path = folder / "bad_forces.csv"
    path.write_text("".join(line + "\n" for line in lines))
    return path


def _trajectory_file(folder, section4, edit):
    """The first rows of the Section IV trajectory file, with ``edit(lines)`` applied."""
    lines = section4["trajectory"].read_text().splitlines()[:6]
    edit(lines)
    path = folder / "bad_traj.csv"
    path.write_text("".join(line + "\n" for line in lines))
    return path


def _set_field(lines, line, column, value):
    header = lines[0].split(",")
    fields = lines[line - 1].split(",")
    fields[header.index(column)] = value
    lines[line - 1] = ",".join(fields)


# Each case: a name, a function (folder, section4) -> (input file, command), and what the message
# must name besides the file: a line and a column, where the problem has one.
BAD_INPUTS = {
    "missing column": (
        lambda d, s: _forces_file(d, ["t,f1,f2,f4,f5,f6"] + [r.replace(",3,", ",") for r in _force_rows()]),
        "forward",
        "line 1",
        "f3",
    ),
    "non-numeric value": (
        lambda d, s: _forces_file(d, [FORCE_HEADER] + _force_rows()[:2] + ["0.002,1,two,3,4,5,6"]),
        "forward",
        "line 4",
        "column f2",
    ),
    "NaN value": (
        lambda d, s: _forces_file(d, [FORCE_HEADER] + _force_rows()[:1] + ["0.001,1,2,3,4,nan,6"]),
        "forward",
        "line 3",
        "column f5",
    ),
    "inf value": (
        lambda d, s: _forces_file(d, [FORCE_HEADER] + ["-inf,1,2,3,4,5,6"] + _force_rows()[1:]),
        "forward",
        "line 2",
        "column t",
    ),
    "repeated t": (
        lambda d, s: _forces_file(d, [FORCE_HEADER] + _force_rows()[:3] + ["0.002,1,2,3,4,5,6"]),
        "forward",
        "line 5",
        "column t: time must strictly increase (0.002 after 0.002)",
    ),
    "decreasing t": (
        lambda d, s: _trajectory_file(d, s, lambda lines: _set_field(lines, 4, "t", "0.0005")),
        "inverse",
        "line 4",
        "column t",
    ),
    "too few fields": (
        lambda d, s: _forces_file(d, [FORCE_HEADER] + _force_rows()[:2] + ["0.002,1,2,3,4,5"]),
        "forward",
        "line 4",
        "fields",
    ),
    "too many fields": (
        lambda d, s: _forces_file(d, [FORCE_HEADER] + ["0,1,2,3,4,5,6,7"] + _force_rows()[1:]),
        "forward",
        "line 2",
        "fields",
    ),
    "empty file": (lambda d, s: _forces_file(d, []), "forward", "empty file", None),
    "header only": (lambda d, s: _forces_file(d, [FORCE_HEADER]), "forward", "no data rows", None),
    "quaternion far from unit norm": (
        lambda d, s: _trajectory_file(d, s, lambda lines: _set_field(lines, 3, "qw", "0.999")),
        "inverse",
        "line 3",
        "qw..qz: quaternion norm 0.999",
    ),
    "non-finite trajectory value": (
        lambda d, s: _trajectory_file(d, s, lambda lines: _set_field(lines, 5, "alx", "NaN")),
        "inverse",
        "line 5",
        "column alx",
    ),
    "missing input file": (lambda d, s: d / "no_such_file.csv", "forward", "cannot read", None),
    "pose outside the stroke": (  # legs of 839 mm against a 270-420 mm stroke, as simulate refuses
        lambda d, s: _trajectory_file(d, s, lambda lines: _set_field(lines, 4, "z", "0.9")),
        "inverse",
        "line 4",
        "leg_1 length 0.8",
    ),
    "semicolon-separated": (  # a spreadsheet's export in a locale whose list separator is ';'
        lambda d, s: _forces_file(d, [FORCE_HEADER.replace(",", ";")] + [r.replace(",", ";") for r in _force_rows()]),
        "forward",
        "line 1",
        "semicolon-separated",
    ),
    "bad initial state": (
        lambda d, s: _trajectory_file(d, s, lambda lines: _set_field(lines, 2, "qz", "0.5")),
        "initial-state",
        "line 2",
        "qw..qz",
    ),
}


def _command(kind, bad, section4, output):
    if kind == "forward":
        return ["forward", bad, "-o", output]
    if kind == "inverse":
        return ["inverse", bad, "-o", output]
    return ["forward", section4["forces"], "-o", output, "--initial-state", bad]


@pytest.mark.parametrize("case", BAD_INPUTS, ids=list(BAD_INPUTS))
def test_bad_input(case, section4, tmp_path, capsys):
    make, kind, where, column = BAD_INPUTS[case]
    inputs, outputs = tmp_path / "in", tmp_path / "out"
    inputs.mkdir()
    outputs.mkdir()
    bad = make(inputs, section4)
    output = outputs / "result.csv"
    code, out, err = run_main(capsys, *_command(kind, bad, section4, output))
    assert code == 2, (out, err)
    assert err.startswith("error: ") and str(bad) in err, err
    assert where in err, err
    if column:
        assert column in err, err
    assert "Traceback" not in err
    assert "np." not in err  # plain numbers, not numpy reprs
    assert not output.exists()
    assert list(outputs.iterdir()) == []  # no temporary either


def test_inverse_computes_poses_outside_the_stroke_when_told_to(section4, platform, tmp_path, capsys):
    high = _trajectory_file(tmp_path, section4, lambda lines: _set_field(lines, 4, "z", "0.9"))
    output = tmp_path / "forces.csv"
    code, out, err = run_main(capsys, "inverse", high, "-o", output, "--allow-outside-stroke")
    assert code == 0, err
    times, sample = csv_io.read_trajectory(high)
    lengths = csv_io.read_columns(output, csv_io.LENGTH_COLUMNS)
    assert lengths["l1"][2] > platform.max_leg_length  # the row at z = 0.9 m is there, as asked
    np.testing.assert_allclose(
        csv_io.read_forces(output)[1], inverse_dynamics(platform, *sample), rtol=1e-12, atol=1e-12
    )


@pytest.mark.parametrize(
    "pose",
    [[], ["--position", "0.01", "-0.005", "0.39", "--orientation", "0", "0", "0.0871557", "0.9961947"]],
    ids=["home", "moved and turned"],
)
def test_platform_prints_the_legs_and_the_holding_forces_of_virtual_work(pose, capsys):
    """The figures a controller needs (msg_docs), against the test reference's geometry and virtual
    work on the platform file read as YAML."""
    import yaml
    from scipy.spatial.transform import Rotation

    import reference

    code, out, err = run_main(capsys, "platform", *pose)
    assert code == 0, err
    shown = yaml.safe_load(out)
    position = np.array(shown["pose"]["position"], dtype=float)
    rotation = Rotation.from_quat(shown["pose"]["orientation"]).as_matrix()
    if not pose:
        np.testing.assert_array_equal(position, reference.CONTRACT.home)
        np.testing.assert_array_equal(rotation, np.eye(3))
    lengths, condition = reference.legs_and_condition(position, rotation)
    np.testing.assert_allclose(shown["leg_lengths"], lengths, rtol=1e-6)
    np.testing.assert_allclose(shown["holding_forces"], reference.holding_forces(position, rotation), rtol=1e-6)
    assert shown["stroke"] == [reference.CONTRACT.min_length, reference.CONTRACT.max_length]
    assert shown["within_stroke"] is True and shown["jacobian_condition"] == pytest.approx(condition, rel=1e-3)


def test_bad_input_through_the_console_script(section4, tmp_path):
    bad = _forces_file(tmp_path, [FORCE_HEADER] + _force_rows()[:1] + ["0.001,1,2,3,x,5,6"])
    output = tmp_path / "out.csv"
    result = run_script("forward", bad, "-o", output)
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.strip() == f"error: {bad}: line 3, column f4: not a number: 'x'"
    assert not output.exists() and temporaries(tmp_path) == []


def _params_file(folder, change):
    text = default_platform_path().read_text()
    path = folder / "platform.yaml"
    path.write_text(change(text))
    return path


BAD_PARAMS = {
    "negative mass": (lambda t: re.sub(r"platform_mass: *[0-9.]+", "platform_mass: -0.815", t), "platform_mass"),
    "zero force limit": (lambda t: re.sub(r"max_force: *[0-9.]+", "max_force: 0", t), "max_force"),
    "missing field": (lambda t: re.sub(r"\n *piston_mass:[^\n]*", "", t), "piston_mass"),
    "not yaml": (lambda t: "platform: [unclosed\n", "YAML"),
}


@pytest.mark.parametrize("case", BAD_PARAMS, ids=list(BAD_PARAMS))
@pytest.mark.parametrize("command", ["inverse", "forward"])
def test_bad_params(case, command, section4, tmp_path, capsys):
    change, field = BAD_PARAMS[case]
    params = _params_file(tmp_path, change)
    output = tmp_path / "out" / "result.csv"
    source = section4["trajectory"] if command == "inverse" else section4["forces"]
    code, out, err = run_main(capsys, command, source, "-o", output, "--params", params)
    assert code == 2, (out, err)
    assert str(params) in err and field in err, err
    assert not output.parent.exists() or list(output.parent.iterdir()) == []


def test_bad_params_through_the_console_script(section4, tmp_path):
    params = _params_file(tmp_path, BAD_PARAMS["negative mass"][0])
    output = tmp_path / "out.csv"
    result = run_script("inverse", section4["trajectory"], "-o", output, "--params", params)
    assert result.returncode == 2
    assert result.stderr.strip() == f"error: {params}: platform_mass: must be positive, got -0.815"
    assert not output.exists() and temporaries(tmp_path) == []


def test_missing_params_file(section4, tmp_path, capsys):
    params = tmp_path / "nowhere.yaml"
    code, _, err = run_main(capsys, "inverse", section4["trajectory"], "-o", tmp_path / "o.csv", "--params", params)
    assert code == 2 and str(params) in err
    assert not (tmp_path / "o.csv").exists()


@pytest.mark.parametrize("dt", ["0", "-0.001", "nan", "inf"])
@pytest.mark.parametrize("command", ["forward", "paper"])
def test_bad_dt(dt, command, section4, tmp_path, capsys):
    output = tmp_path / "out"
    if command == "forward":
        args = ["forward", section4["forces"], "-o", output / "traj.csv"]
    else:
        args = ["paper", "-o", output]
    code, out, err = run_main(capsys, *args, f"--dt={dt}")
    assert code == 2, (out, err)
    assert "--dt" in err
    assert not output.exists()


def test_bad_choice_is_a_usage_error(section4, tmp_path, capsys):
    code, _, err = run_main(capsys, "forward", section4["forces"], "-o", tmp_path / "o.csv", "--interp", "quadratic")
    assert code == 2 and "invalid choice" in err
    assert not (tmp_path / "o.csv").exists()


def test_failed_runs_do_not_clobber_an_existing_output(section4, tmp_path, capsys):
    output = tmp_path / "result.csv"
    output.write_text("precious\n")
    bad_forces = _forces_file(tmp_path, [FORCE_HEADER] + _force_rows()[:2] + ["0.001,1,2,3,4,5,6"])
    bad_trajectory = _trajectory_file(tmp_path, section4, lambda lines: _set_field(lines, 3, "qw", "2"))
    params = _params_file(tmp_path, BAD_PARAMS["negative mass"][0])
    failing = [
        ["forward", bad_forces, "-o", output],
        ["inverse", bad_trajectory, "-o", output],
        ["forward", section4["forces"], "-o", output, "--initial-state", bad_trajectory],
        ["inverse", section4["trajectory"], "-o", output, "--params", params],
        ["forward", section4["forces"], "-o", output, "--dt", "0"],
        ["forward", section4["forces"], "-o", output, "--integrator", "nope"],
    ]
    for args in failing:
        code, _, err = run_main(capsys, *args)
        assert code == 2, (args, err)
        assert output.read_text() == "precious\n", args
    assert temporaries(tmp_path) == []


# --- paper ----------------------------------------------------------------------------------


def test_paper(tmp_path):
    folder = tmp_path / "paper"
    result = run_script("paper", "-o", folder)
    assert result.returncode == 0, result.stderr
    stdout = result.stdout
    assert "Section III" in stdout and "Section IV" in stdout
    # A line per stage as it goes, with the seconds since the start, before the table.
    stages = re.findall(r"^\[ *(\d+\.\d) s\] (.*)$", stdout, flags=re.MULTILINE)
    assert [text.split(":")[0] for _, text in stages] == [
        "Sections III and IV",
        "Section IV forward run",
        "Section IV forward run",
        "plots and CSV files written to " + str(folder) + "/",
    ], stages
    assert "paper-euler" in stages[1][1] and "rk4" in stages[2][1]
    assert [float(t) for t, _ in stages] == sorted(float(t) for t, _ in stages)
    assert stdout.index(stages[-1][1]) < stdout.index("Section III: z = z0")

    # Every file the command lists exists; PNGs are real images, CSVs follow the contract.
    listed = re.findall(r"^  (\S+\.(?:png|csv))$", stdout, flags=re.MULTILINE)
    assert len(listed) == int(re.search(r"wrote (\d+) files", stdout).group(1))
    assert sorted(p.name for p in folder.iterdir()) == sorted(listed)
    pngs = [name for name in listed if name.endswith(".png")]
    assert {"section3_legs.png", "section4_inverse.png", "section4_forward.png"} <= set(pngs)
    for name in pngs:
        data = (folder / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE), name
        assert len(data) > 10_000, name
        assert b"IEND" in data[-16:], name
    for name in (name for name in listed if name.endswith(".csv")):
        if name.endswith("_forces.csv"):
            times, forces = csv_io.read_forces(folder / name)
            assert forces.shape == (1001, 6)
        else:
            times, sample = csv_io.read_trajectory(folder / name)
            assert sample.position.shape == (1001, 3)
        assert times[0] == 0.0 and times[-1] == 1.0, name

    # The table: RK4 reproduces the motion (measured ~2.4e-8 mm, ~7e-8 deg); the paper's Euler does not.
    rows = {
        m.group(1): [float(x) for x in m.group(2, 3, 4, 5)]
        for m in re.finditer(r"^  (rk4|paper-euler)\s+(\S+)\s+(\S+)\s+(\S+)\s+(\S+)$", stdout, flags=re.MULTILINE)
    }
    assert set(rows) == {"rk4", "paper-euler"}, stdout
    dt_ms, position_mm, orientation_deg, final_z_mm = rows["rk4"]
    assert dt_ms == 1.0
    assert position_mm < 1e-4 and orientation_deg < 1e-4 and abs(final_z_mm) < 1e-4
    assert rows["paper-euler"][1] > 0.1


def test_output_path_that_is_a_folder_is_a_clean_error(tmp_path, capsys):
    from stewart_ros.model.platform import paper_platform
    from stewart_ros.model.trajectories import PaperSectionIV

    platform = paper_platform()
    times = np.linspace(0.0, 0.1, 11)
    trajectory = tmp_path / "traj.csv"
    csv_io.write_columns(trajectory, csv_io.trajectory_columns(times, PaperSectionIV(platform.home_position)(times)))
    folder = tmp_path / "out"
    folder.mkdir()
    assert cli.main(["inverse", str(trajectory), "-o", str(folder)]) == 1
    assert "error:" in capsys.readouterr().err
    assert list(folder.iterdir()) == [] and not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
