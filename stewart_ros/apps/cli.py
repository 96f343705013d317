"""``stewart-ros``: the offline command line (no ROS needed), and the demo, the bag verbs (bag_cli.py) and
the ROS tools (ros_cli.py), which start rclpy.

    stewart-ros inverse TRAJ.csv -o FORCES.csv [--params PLATFORM.yaml] [--allow-outside-stroke]
    stewart-ros forward FORCES.csv -o TRAJ.csv [--params ...] [--initial-state TRAJ.csv]
                        [--integrator rk4|semi-implicit|paper-euler] [--dt S] [--interp cubic|linear|zoh]
    stewart-ros simulate TRAJ.csv -o RUN.csv [--params ...] [--kp KP] [--kd KD] [--control-period S]
                         [--physics-step S] [--integrator ...] [--duration S]
    stewart-ros paper [-o DIR]
    stewart-ros urdf [--params PLATFORM.yaml] [-o FILE.urdf] [--base-frame F] [--platform-frame F]
    stewart-ros geometry -o PLATFORM.yaml [...] | platform [--params ...] | workspace [...] | demo [...]
    stewart-ros sweep SPEC.yaml -o DIR [--dask ADDRESS | --dask local[:N]] [--resume] [--replay I]

Exit codes: 0 success, 2 bad input (the message names the file, line and column), 1 other failure.
"""

from __future__ import annotations

import argparse
import faulthandler
import math
import signal
import sys
from pathlib import Path

import numpy as np

# The model (numba, scipy) is imported where a command needs it: the ROS tools, which do not, start
# 1.5 s sooner (stewart_ros.apps.ros_cli).


def _platform(args):
    from stewart_ros.model.platform import default_platform_path, load_platform

    return load_platform(args.params or default_platform_path())


def _with_lengths(columns: dict, platform, sample) -> dict:
    from stewart_ros import csv_io
    from stewart_ros.model.kinematics import leg_lengths

    lengths = leg_lengths(platform, sample.position, sample.rotation)
    columns.update({name: lengths[:, k] for k, name in enumerate(csv_io.LENGTH_COLUMNS)})
    return columns


def command_inverse(args) -> int:
    from stewart_ros import csv_io
    from stewart_ros.model.dynamics import inverse_dynamics
    from stewart_ros.sim.controller import Rejected, check_poses

    platform = _platform(args)
    times, sample = csv_io.read_trajectory(args.trajectory)
    if not args.allow_outside_stroke:  # as simulate and the controller refuse such a pose
        try:
            check_poses(
                platform, sample.position, sample.rotation, math.inf, lambda k: f"{args.trajectory}: line {k + 2}"
            )
        except Rejected as error:
            raise csv_io.CsvError(f"{error} (--allow-outside-stroke computes its forces all the same)") from None
    forces = inverse_dynamics(platform, *sample)
    if not np.all(np.isfinite(forces)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(forces), axis=1))[0])
        raise csv_io.CsvError(f"{args.trajectory}: line {bad + 2}: singular pose, the leg forces are not finite")
    csv_io.write_columns(args.output, _with_lengths(csv_io.force_columns(times, forces), platform, sample))
    print(f"wrote {len(times)} rows of leg forces to {args.output}")
    return 0


def command_forward(args) -> int:
    from stewart_ros import csv_io
    from stewart_ros.model.integrators import integrate, interpolated_forces
    from stewart_ros.model.state import PlatformState
    from stewart_ros.model.trajectories import TrajectorySample

    platform = _platform(args)
    times, forces = csv_io.read_forces(args.forces)
    if args.initial_state:
        _, start = csv_io.read_trajectory(args.initial_state)
        initial = PlatformState(start.position[0], start.rotation[0], start.velocity[0], start.angular_velocity[0])
    else:
        initial = PlatformState.at_rest(platform.home_position)
    solution = integrate(
        platform, initial, interpolated_forces(times, forces, args.interp), times, dt=args.dt, method=args.integrator
    )
    sample = TrajectorySample(*solution[1:])
    if not all(np.all(np.isfinite(x)) for x in sample):
        print("error: the integration diverged (non-finite state); try a smaller --dt", file=sys.stderr)
        return 1
    csv_io.write_columns(args.output, _with_lengths(csv_io.trajectory_columns(times, sample), platform, sample))
    print(f"wrote {len(times)} rows of platform motion to {args.output} ({args.integrator}, dt = {args.dt} s)")
    return 0


def command_simulate(args) -> int:
    from stewart_ros import csv_io
    from stewart_ros.model.rotations import rotation_angle_between
    from stewart_ros.model.trajectories import SampledTrajectory
    from stewart_ros.sim.api import simulate

    platform = _platform(args)
    times, sample = csv_io.read_trajectory(args.trajectory)
    if times[0] < 0.0:
        raise csv_io.CsvError(
            f"{args.trajectory}: line 2, column t: the trajectory starts before t = 0 ({float(times[0])!r})"
        )
    try:
        trajectory = SampledTrajectory(times, *sample)
        run = simulate(
            trajectory,
            platform=platform,
            kp=args.kp,
            kd=args.kd,
            control_period=args.control_period,
            physics_step=args.physics_step,
            integrator=args.integrator,
            duration=args.duration,
        )
    except ValueError as error:
        raise csv_io.CsvError(f"{args.trajectory}: {error}") from None
    columns = csv_io.trajectory_columns(run.times, run.sample)
    columns.update(csv_io.force_columns(run.times, run.forces))
    columns.update({name: run.leg_lengths[:, k] for k, name in enumerate(csv_io.LENGTH_COLUMNS)})
    csv_io.write_columns(args.output, columns)
    position_error = np.linalg.norm(run.position - run.desired.position, axis=1).max()
    angle_error = rotation_angle_between(run.desired.rotation, run.rotation).max()
    print(
        f"wrote {len(run.times)} rows to {args.output} ({args.integrator}, control period {args.control_period} s, "
        f"kp {args.kp:g}, kd {args.kd:g}): max tracking error {position_error * 1e3:.3g} mm, "
        f"{np.degrees(angle_error):.3g} deg; leg forces {run.forces.min():.3g} to {run.forces.max():.3g} N"
    )
    if run.fault:
        print(f"error: {run.fault}", file=sys.stderr)
        return 1
    return 0


def command_paper(args) -> int:
    from stewart_ros.apps import paper, paper_plots
    from stewart_ros.apps.progress import Progress

    platform = _platform(args)
    out = Path(args.output)
    progress = Progress()
    results = paper.run_paper(platform, dt=args.dt, say=progress)
    written = paper_plots.write_outputs(results, platform, out)
    progress(f"plots and CSV files written to {out}/")
    print()
    print(paper.summary_table(results))
    print(f"\nwrote {len(written)} files to {out}/:")
    for path in written:
        print(f"  {path.name}")
    return 0


def command_demo(args) -> int:
    from stewart_ros.apps import demo
    from stewart_ros.apps.progress import Progress

    platform = _platform(args)
    results, files = demo.run_demo(
        platform,
        Path(args.output),
        args.kp,
        args.kd,
        feedforward=not args.no_feedforward,
        record=not args.no_record,
        say=Progress(),
    )
    print()
    print(demo.summary(results))
    print()
    print(demo.files_text(files))
    print(f"node logs: {args.output}/*.log")
    failures = "\n".join(r.failures() for r in results if r.failures())
    if failures:
        print(f"a process of the run did not exit cleanly:\n{failures}", file=sys.stderr)
    if files.problems:  # printed above with the files
        print("the demo did not write every file it should", file=sys.stderr)
    return 1 if failures or files.problems else 0


def command_urdf(args) -> int:
    from stewart_ros.description.urdf import robot_description

    text = robot_description(_platform(args), base_frame=args.base_frame, platform_frame=args.platform_frame)
    if args.output:
        Path(args.output).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


def command_geometry(args) -> int:
    from stewart_ros.bags.outputs import write_bytes_atomically
    from stewart_ros.model.geometry import SymmetricLayout, platform_yaml, symmetric_platform
    from stewart_ros.model.platform import load_platform

    template = _platform(args)
    layout = SymmetricLayout(
        base_radius=args.base_radius,
        platform_radius=args.platform_radius,
        base_angle=math.radians(args.base_angle),
        platform_angle=math.radians(args.platform_angle),
        base_z=args.base_z,
        platform_z=args.platform_z,
    )
    changes = {name: getattr(args, name) for name in GEOMETRY_OPTIONS if getattr(args, name) is not None}
    platform = symmetric_platform(layout, template.replace(**changes) if changes else template, args.height)
    header = (
        f"A symmetric 6-6 Stewart platform (stewart-ros geometry): base hinges on a {args.base_radius:g} m circle, "
        f"pairs +-{args.base_angle:g} deg;\nplatform hinges on a {args.platform_radius:g} m circle, pairs "
        f"+-{args.platform_angle:g} deg; home {platform.home_position[2]:g} m. SI units (REP-103);\nframes and "
        f"fields as in config/paper_platform.yaml."
    )
    write_bytes_atomically(Path(args.output), platform_yaml(platform, header).encode())
    load_platform(args.output)  # read back: what the nodes will read
    print(f"wrote {args.output}")
    return 0


def command_platform(args) -> int:
    from stewart_ros.apps import platform_report
    from stewart_ros.model.rotations import quaternion_to_matrix

    platform = _platform(args)
    position = None if args.position is None else np.array(args.position, dtype=float)
    rotation = None
    if args.orientation is not None:
        x, y, z, w = args.orientation
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        if not (np.all(np.isfinite(args.orientation)) and abs(norm - 1.0) <= 1e-3):
            print(f"error: --orientation must be a unit quaternion x y z w, got norm {norm:g}", file=sys.stderr)
            return 2
        rotation = quaternion_to_matrix(np.array([w, x, y, z]) / norm)
    if position is not None and not np.all(np.isfinite(position)):
        print("error: --position must be three finite numbers (m)", file=sys.stderr)
        return 2
    print(platform_report.report(platform, args.params or "the paper's platform", position, rotation))
    return 0


def command_workspace(args) -> int:
    from stewart_ros.apps import workspace_report
    from stewart_ros.model.workspace import constant_orientation_workspace

    if not (math.isfinite(args.step) and args.step > 0) or not (args.max_condition >= 1):
        print("error: --step must be a positive length (m) and --max-condition at least 1", file=sys.stderr)
        return 2
    platform = _platform(args)
    workspace = constant_orientation_workspace(platform, step=args.step, max_condition=args.max_condition)
    name = args.params or "the paper's platform"
    print(workspace_report.summary(workspace, name))
    for path in workspace_report.write(
        workspace, platform.home_position, Path(args.output), f"stewart-ros workspace: {name}, at the home orientation"
    ):
        print(f"wrote {path}")
    return 0


# Fields of the template (--params) that geometry can set (leg masses and inertias, the stroke).
GEOMETRY_OPTIONS = (
    "platform_mass",
    "cylinder_mass",
    "piston_mass",
    "cylinder_com_distance",
    "piston_com_distance",
    "leg_transverse_inertia",
    "min_leg_length",
    "max_leg_length",
    "max_force",
)


def build_parser() -> argparse.ArgumentParser:
    from stewart_ros import csv_io
    from stewart_ros.model.integrators import INTEGRATORS, INTERPOLATIONS

    parser = argparse.ArgumentParser(
        prog="stewart-ros",
        description="The stewart_ros command: offline tools (inverse and forward dynamics and the closed loop of "
        "a Stewart platform on CSV files, SI units; the reproduction of Jing & Li (2022); platform files), the "
        "demo over ROS 2, bags without rosbag2, and topic, param, service and diagnostics tools for "
        "installations without the ros2 CLI.",
        epilog="CSV contract: trajectory columns "
        + ",".join(csv_io.TRAJECTORY_COLUMNS)
        + "; force columns "
        + ",".join(csv_io.FORCE_COLUMNS)
        + ". Extra columns are allowed.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    params = argparse.ArgumentParser(add_help=False)
    params.add_argument("--params", metavar="PLATFORM.yaml", help="platform file (default: the paper's platform)")

    inverse = commands.add_parser(
        "inverse",
        parents=[params],
        help="leg forces of a trajectory (eq. 22)",
        description="Leg forces (N) that produce each row of a trajectory CSV, by "
        "inverse dynamics (paper eq. 22). Writes t,f1..f6 and leg lengths l1..l6 (m). "
        "Exit code 2 for a pose whose legs are outside the platform's stroke limits, "
        "naming the line and the leg.",
    )
    inverse.add_argument("trajectory", metavar="TRAJ.csv", help="trajectory CSV (pose, twist, accelerations)")
    inverse.add_argument("-o", "--output", required=True, metavar="FORCES.csv", help="output force CSV")
    inverse.add_argument(
        "--allow-outside-stroke",
        action="store_true",
        help="compute the forces of poses whose legs are outside the stroke limits too (refused by "
        "default, as simulate and the nodes refuse them)",
    )
    inverse.set_defaults(run=command_inverse)

    forward = commands.add_parser(
        "forward",
        parents=[params],
        help="platform motion under leg forces (eq. 24)",
        description="Integrate the platform's motion under the leg forces of a "
        "force CSV; one output row per row of the force file.",
    )
    forward.add_argument("forces", metavar="FORCES.csv", help="force CSV (t,f1..f6)")
    forward.add_argument("-o", "--output", required=True, metavar="TRAJ.csv", help="output trajectory CSV")
    forward.add_argument(
        "--initial-state",
        metavar="TRAJ.csv",
        help="start from the first row of this trajectory CSV (default: home, at rest)",
    )
    forward.add_argument("--integrator", choices=INTEGRATORS, default="rk4", help="default: %(default)s")
    forward.add_argument(
        "--dt", type=float, default=1e-3, metavar="SECONDS", help="integration step, s (default: %(default)s)"
    )
    forward.add_argument(
        "--interp", choices=INTERPOLATIONS, default="cubic", help="forces between samples (default: %(default)s)"
    )
    forward.set_defaults(run=command_forward)

    simulate = commands.add_parser(
        "simulate",
        parents=[params],
        help="closed loop: the platform under the computed-torque controller",
        description="Run the desired trajectory of a trajectory CSV under the computed-torque controller and the "
        "simulator's limits (stroke end stops, max_force), in one process, as the simulator node with controller: "
        "computed_torque does. Writes one row per control period: the simulated motion (the trajectory columns), "
        "the commanded forces f1..f6 (N) and the leg lengths l1..l6 (m). Exit code 1 if the platform left its "
        "workspace (the rows up to then are written).",
    )
    simulate.add_argument(
        "trajectory",
        metavar="TRAJ.csv",
        help="desired trajectory CSV (t >= 0); the platform starts in its state at t = 0",
    )
    simulate.add_argument("-o", "--output", required=True, metavar="RUN.csv", help="output CSV")
    simulate.add_argument(
        "--kp", type=float, default=2500.0, help="1/s^2 (default: %(default)s; 0 with --kd 0: feed-forward)"
    )
    simulate.add_argument("--kd", type=float, default=100.0, help="1/s (default: %(default)s)")
    simulate.add_argument(
        "--control-period",
        type=float,
        default=1e-3,
        metavar="S",
        help="s between commands, each held over its period (default: %(default)s)",
    )
    simulate.add_argument(
        "--physics-step", type=float, default=1e-3, metavar="S", help="s, the integrator's step (default: %(default)s)"
    )
    simulate.add_argument("--integrator", choices=INTEGRATORS, default="rk4", help="default: %(default)s")
    simulate.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="s to simulate (default: to the trajectory's last point)",
    )
    simulate.set_defaults(run=command_simulate)

    paper = commands.add_parser(
        "paper",
        parents=[params],
        help="reproduce the paper's experiments",
        description="Reproduce Sections III and IV of Jing & Li (2022): prints a "
        "table and writes PNG plots and CSV files.",
    )
    paper.add_argument(
        "-o", "--output", default="out/paper", metavar="DIR", help="output folder (default: %(default)s)"
    )
    paper.add_argument(
        "--dt",
        type=float,
        default=1e-3,
        metavar="SECONDS",
        help="integration step of the forward runs, s (default: %(default)s)",
    )
    paper.set_defaults(run=command_paper)

    demo = commands.add_parser(
        "demo",
        parents=[params],
        help="the paper's Section IV example over ROS 2",
        description="Start the simulator, inverse_dynamics and trajectory_publisher nodes "
        "as separate processes (lockstep, 1 ms), run the paper's Section IV example and "
        "print the tracking errors and leg forces; then the same with feed-forward only.",
    )
    demo.add_argument("-o", "--output", default="out/demo", metavar="DIR", help="logs (default: %(default)s)")
    demo.add_argument("--kp", type=float, default=2500.0, help="1/s^2 (default: %(default)s)")
    demo.add_argument("--kd", type=float, default=100.0, help="1/s (default: %(default)s)")
    demo.add_argument("--no-feedforward", action="store_true", help="skip the feed-forward-only run")
    demo.add_argument("--no-record", action="store_true", help="no bag, .rrd or screenshot")
    demo.set_defaults(run=command_demo)

    urdf = commands.add_parser(
        "urdf",
        parents=[params],
        help="the URDF of the platform",
        description="Print (or write) the URDF that robot_state_publisher, RViz and "
        "Foxglove show the platform with (tree: stewart_ros/description/urdf.py).",
    )
    urdf.add_argument("-o", "--output", metavar="FILE.urdf", help="write it here instead of printing it")
    urdf.add_argument("--base-frame", default="base", help="root link (default: %(default)s)")
    urdf.add_argument("--platform-frame", default="platform", help="platform link (default: %(default)s)")
    urdf.set_defaults(run=command_urdf)

    from stewart_ros.model.geometry import PAPER, PAPER_HOME_HEIGHT

    geometry = commands.add_parser(
        "geometry",
        parents=[params],
        help="a platform file of a symmetric 6-6 layout",
        description="Write a platform file whose hinges follow the symmetric 6-6 layout (stewart_ros/model/geometry.py): "
        "the base hinges in three pairs on one circle, the platform hinges in three pairs on another, each leg "
        "ending at the neighbouring pair. The other fields come from --params (default: the paper's platform) or "
        "the options below. Every default is the paper's platform. Exit code 2 if the result is not physical "
        "(a home pose outside the stroke or singular, among others), naming why.",
    )
    geometry.add_argument("-o", "--output", required=True, metavar="PLATFORM.yaml", help="platform file to write")
    for name, default, unit, meaning in (
        ("base-radius", PAPER.base_radius, "m", "radius of the base hinge circle"),
        ("platform-radius", PAPER.platform_radius, "m", "radius of the platform hinge circle"),
        ("base-angle", math.degrees(PAPER.base_angle), "deg", "half the angle between the two base hinges of a pair"),
        (
            "platform-angle",
            math.degrees(PAPER.platform_angle),
            "deg",
            "half the angle between the two platform hinges of a pair (small: a 6-3 layout)",
        ),
        ("base-z", PAPER.base_z, "m", "height of the base hinges in the base frame"),
        ("platform-z", PAPER.platform_z, "m", "height of the platform hinges in the platform frame"),
        ("height", PAPER_HOME_HEIGHT, "m", "home height of the platform origin above the base origin"),
    ):
        geometry.add_argument(
            f"--{name}", type=float, default=default, help=f"{unit}, {meaning} (default: %(default).6g)"
        )
    for name in GEOMETRY_OPTIONS:
        geometry.add_argument(
            f"--{name.replace('_', '-')}",
            dest=name,
            type=float,
            default=None,
            help="SI units, as in the platform file (default: from --params)",
        )
    geometry.set_defaults(run=command_geometry)

    platform = commands.add_parser(
        "platform",
        parents=[params],
        help="what a controller needs of a platform: pose, legs, holding forces",
        description="Print, as YAML, what a controller's author needs of a platform file at a pose (default: home): "
        "the pose, the six leg lengths, the stroke, the leg forces that hold the platform at rest there, max_force, "
        "cond(J) and the masses. SI units, base frame, legs leg_1..leg_6 in the order of the file's base_points.",
    )
    platform.add_argument(
        "--position",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="m, the platform frame's origin in base (default: the file's home_position)",
    )
    platform.add_argument(
        "--orientation", type=float, nargs=4, metavar=("X", "Y", "Z", "W"), help="unit quaternion (default: 0 0 0 1)"
    )
    platform.set_defaults(run=command_platform)

    workspace = commands.add_parser(
        "workspace",
        parents=[params],
        help="where the platform can go, and at what cost",
        description="The constant-orientation workspace at the home orientation (stewart_ros/model/workspace.py): "
        "every grid point where each leg is within its stroke, the platform above its base hinges and cond(J) at "
        "most --max-condition. Prints its extent in x, y, z and its volume; writes DIR/workspace.png (slices through "
        "home coloured by cond(J) and by the largest leg force holding the platform still) and DIR/workspace.npz.",
    )
    workspace.add_argument("-o", "--output", default="out/workspace", metavar="DIR", help="default: %(default)s")
    workspace.add_argument("--step", type=float, default=0.005, metavar="M", help="grid step, m (default: %(default)s)")
    workspace.add_argument(
        "--max-condition",
        type=float,
        default=500.0,
        metavar="C",
        help="largest cond(J) counted as reachable (default: %(default)s, as the nodes' max_jacobian_condition)",
    )
    workspace.set_defaults(run=command_workspace)

    from stewart_ros.apps.bag_cli import add_bag_commands
    from stewart_ros.apps.ros_cli import add_ros_commands
    from stewart_ros.sweep.cli import add_sweep_command

    add_bag_commands(commands)
    add_ros_commands(commands)
    add_sweep_command(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    from stewart_ros.apps import ros_cli

    argv = sys.argv[1:] if argv is None else argv
    try:  # stacks on demand, as the nodes have them (a hung `bag record`)
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    except ValueError:  # io.UnsupportedOperation: called in-process with a stderr that has no file
        pass
    if argv[:1] in ([name] for name in ros_cli.COMMANDS):
        return ros_cli.main(argv)  # without the model's imports
    from stewart_ros import csv_io
    from stewart_ros.model.platform import PlatformError

    args = build_parser().parse_args(argv)
    for option in ("dt", "control_period", "physics_step", "duration"):
        value = getattr(args, option, None)
        if value is not None and not (np.isfinite(value) and value > 0):
            print(
                f"error: --{option.replace('_', '-')} must be a positive number of seconds, got {value}",
                file=sys.stderr,
            )
            return 2
    for option in ("kp", "kd"):
        value = getattr(args, option, None)
        if value is not None and not (np.isfinite(value) and value >= 0):
            print(f"error: --{option} must be a finite number >= 0, got {value}", file=sys.stderr)
            return 2
    try:
        return args.run(args)
    except (csv_io.CsvError, PlatformError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"error: {error.filename or ''}: {error.strerror or error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
