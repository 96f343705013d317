"""Speed of the model against MuJoCo's on the same mechanism, measured in one run: prints tables and
writes a plot of cost against accuracy; asserts nothing (machines here are shared and noisy: read
the ratios, each measured against its peer in the same run, and the load printed with them).

    .venv/bin/python bench/bench_model.py [--quick] [--png PATH]

Targets on a 2-core machine: one RK4 step <= 0.5 x one MuJoCo mj_step (RK4) of the same mechanism;
batched inverse dynamics >= 200,000 samples/s.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform as host
import sys
import time
from pathlib import Path

import numpy as np

from stewart_ros.apps.progress import Progress
from stewart_ros.model.dynamics import forward_acceleration, inverse_dynamics
from stewart_ros.model.integrators import (
    PaperEulerState,
    integrate,
    paper_euler_step,
    rk4_step,
    semi_implicit_euler_step,
)
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import PaperSectionIV

# The MuJoCo model of the mechanism is test support (test/support), not part of the installed package.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "test"))

RK4_TARGET = 0.5  # ours / MuJoCo's, one RK4 step each
BATCH_TARGET = 200_000  # samples/s
DURATION = 0.5  # s of Section IV for the accuracy sweep (the mechanism is open-loop unstable: errors grow)
# Our integrators at a few steps each: RK4 is fourth order, the Euler schemes first.
OUR_TIMESTEPS = {
    "rk4": (5e-3, 2e-3, 1e-3, 5e-4),
    "semi-implicit": (1e-3, 5e-4, 2e-4, 1e-4),
    "paper-euler": (1e-3, 5e-4, 2e-4, 1e-4),
}
QUICK_TIMESTEPS = {"rk4": (2e-3, 1e-3), "semi-implicit": (1e-3, 2e-4), "paper-euler": (1e-3, 2e-4)}
MUJOCO_QUICK_TIMESTEPS = (1e-3, 1e-4, 2e-5)


def best_of(function, repeats: int, rounds: int = 5) -> float:
    """Seconds per call: the best of several rounds (the least disturbed by other load)."""
    function()  # compile / warm up
    best = np.inf
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(repeats):
            function()
        best = min(best, (time.perf_counter() - start) / repeats)
    return best


def table(headers: list[str], rows: list[list], right: set[int] | None = None) -> str:
    """Columns as wide as their widest cell; the columns in right (default: all but the first)
    aligned right, as numbers are."""
    right = set(range(1, len(headers))) if right is None else right
    cells = [[str(c) for c in headers]] + [[("-" if c is None else str(c)) for c in row] for row in rows]
    widths = [max(len(row[k]) for row in cells) for k in range(len(headers))]
    lines = []
    for n, row in enumerate(cells):
        lines.append(
            "  ".join(c.rjust(w) if k in right else c.ljust(w) for k, (c, w) in enumerate(zip(row, widths))).rstrip()
        )
        if n == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _us(seconds: float) -> str:
    return f"{seconds * 1e6:.1f}"


def _ratio(value: float, peer: float | None) -> str | None:
    return None if peer is None else f"{value / peer:.2f}"


def _verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def measured_when() -> str:
    """The date and the machine's load, which the figures depend on."""
    load = os.getloadavg()
    now = datetime.datetime.now(datetime.timezone.utc).astimezone()
    return (
        f"{now:%Y-%m-%d %H:%M %Z}, {os.cpu_count()} cores, load average {load[0]:.2f} / {load[1]:.2f} / "
        f"{load[2]:.2f} (1, 5, 15 min)"
    )


def versions() -> str:
    text = f"python {host.python_version()}, numpy {np.__version__}"
    try:
        import mujoco

        text += f", mujoco {mujoco.__version__}"
    except ImportError:
        pass
    return text


class MujocoPeers:
    """MuJoCo's calls on the same mechanism (test/support/mujoco_model.py), at the same
    Section IV state as ours, each timed the same way."""

    def __init__(self, platform, trajectory, sample, repeats: int):
        import mujoco

        from support import mujoco_model as mm

        self.version = mujoco.__version__
        run = mm.driven_run(platform, trajectory, DURATION, 1e-3)  # RK4, forces at the step midpoints
        model, data = run.model, mujoco.MjData(run.model)
        qpos, qvel, qacc = mm.mechanism_state(
            mm.leg_layout(platform), run.addresses, model.nq, model.nv, platform.platform_points, *sample
        )
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_forward(model, data)
        self.forward = best_of(lambda: mujoco.mj_forward(model, data), repeats)
        data.qacc[:] = qacc
        self.inverse = best_of(lambda: mujoco.mj_inverse(model, data), repeats)
        # Steps along the driven run (a state that moves as the platform does), not from one state.
        self.rk4_step = mm.time_mj_step(run, max_steps=repeats) * 1e-6
        euler = mm.driven_run(platform, trajectory, DURATION, 1e-3, integrator="Euler")
        self.euler_step = mm.time_mj_step(euler, max_steps=repeats) * 1e-6


def cost_table(platform, trajectory, sample, repeats: int, say) -> tuple[str, dict, MujocoPeers | None]:
    state = PlatformState(sample.position, sample.rotation, sample.velocity, sample.angular_velocity)
    tau = inverse_dynamics(platform, *sample)
    constant = lambda t: tau  # noqa: E731
    ours = {
        "inverse": best_of(lambda: inverse_dynamics(platform, *sample), repeats),
        "forward": best_of(lambda: forward_acceleration(platform, *state, tau), repeats),
        "rk4": best_of(lambda: rk4_step(platform, state, 0.0, 1e-3, constant), repeats),
        "semi-implicit": best_of(lambda: semi_implicit_euler_step(platform, state, 0.0, 1e-3, constant), repeats),
        "paper-euler": best_of(
            lambda: paper_euler_step(platform, PaperEulerState.from_state(state), 0.0, 1e-3, constant), repeats
        ),
    }
    say("timed our calls")
    try:
        peers = MujocoPeers(platform, trajectory, sample, repeats)
        say("timed MuJoCo's calls on the same mechanism")
    except ImportError as error:
        peers = None
        say(f"MuJoCo peers skipped: {error}")
    n = repeats * 100 // 3  # 10,000 samples, or 100,000
    batch = trajectory(np.linspace(0.0, 1.0, n))
    inverse_dynamics(platform, *trajectory(np.linspace(0.0, 1.0, 10)))
    batched = n / min(_timed(lambda: inverse_dynamics(platform, *batch)) for _ in range(3))
    looped = 1.0 / ours["inverse"]
    say(f"timed batched inverse dynamics ({n} samples)")

    def row(what: str, key: str, peer_name: str, peer_key: str, target: str = "") -> list:
        peer = None if peers is None else getattr(peers, peer_key)
        return [what, _us(ours[key]), peer_name, None if peer is None else _us(peer), _ratio(ours[key], peer), target]

    rk4_target = ""
    if peers is not None:
        rk4_target = f"<= {RK4_TARGET}: {_verdict(ours['rk4'] / peers.rk4_step <= RK4_TARGET)}"
    rows = [
        row("inverse dynamics, one state (eq. 22)", "inverse", "MuJoCo mj_inverse", "inverse"),
        row("forward acceleration, one state (eq. 24)", "forward", "MuJoCo mj_forward", "forward"),
        row("RK4 step, dt = 1 ms", "rk4", "MuJoCo mj_step, RK4", "rk4_step", rk4_target),
        row("semi-implicit Euler step", "semi-implicit", "MuJoCo mj_step, Euler", "euler_step"),
        row("paper's Euler step (eqs. 25-26)", "paper-euler", "MuJoCo mj_step, Euler", "euler_step"),
    ]
    costs = table(
        [
            "figure (one call, best of 5 rounds)",
            "ours (us)",
            "peer, same mechanism, same run",
            "peer (us)",
            "ours / peer",
            "target",
        ],
        rows,
        right={1, 3, 4},
    )
    batch_rows = [
        [
            f"batched inverse dynamics, {n} samples",
            f"{batched:,.0f}",
            "one state per call, in a loop",
            f"{looped:,.0f}",
            f"{batched / looped:.1f}",
            f">= {BATCH_TARGET:,}/s: {_verdict(batched >= BATCH_TARGET)}",
        ]
    ]
    throughput = table(
        ["figure", "samples/s", "peer, same run", "samples/s", "speed-up", "target"], batch_rows, right={1, 3, 4}
    )
    return costs + "\n\n" + throughput, ours, peers


def _timed(function) -> float:
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


def our_accuracy(platform, trajectory, method: str, dt: float) -> float:
    """Max position error (m) over DURATION of our integrator at dt, driven by the inverse-dynamics
    forces of the trajectory at every stage time, against the trajectory."""
    times = np.arange(int(round(DURATION / max(dt, 1e-3))) + 1) * max(dt, 1e-3)
    start = trajectory(0.0)
    solution = integrate(
        platform,
        PlatformState(start.position, start.rotation, start.velocity, start.angular_velocity),
        lambda t: inverse_dynamics(platform, *trajectory(t)),
        times,
        dt=dt,
        method=method,
    )
    return float(np.max(np.linalg.norm(solution.position - trajectory(times).position, axis=1)))


def accuracy_sweep(platform, trajectory, step_costs: dict, quick: bool, say) -> tuple[str, list, dict | None]:
    """Cost of one simulated millisecond against the position error over Section IV, for our
    integrators at a few steps and MuJoCo's RK4 at many (rows: simulator, dt, error, cost)."""
    points = []
    for method, steps in (QUICK_TIMESTEPS if quick else OUR_TIMESTEPS).items():
        for dt in steps:
            points.append(
                (f"ours, {method}", dt, our_accuracy(platform, trajectory, method, dt), step_costs[method] * 1e-3 / dt)
            )
        say(f"accuracy of our {method} at dt = {', '.join(f'{dt:g}' for dt in steps)} s")
    report = None
    try:
        from support.mujoco_model import mujoco_step_benchmark

        options = {"timesteps": MUJOCO_QUICK_TIMESTEPS} if quick else {}
        report = mujoco_step_benchmark(platform, duration=DURATION, **options)
        for row in report["rows"]:
            points.append(
                (
                    "MuJoCo, RK4",
                    row["timestep"],
                    row["position_error_m"],
                    row["mj_step_us"] * 1e-6 * 1e-3 / row["timestep"],
                )
            )
        say(f"accuracy and cost of MuJoCo's RK4 at {len(report['rows'])} timesteps")
    except ImportError as error:
        say(f"MuJoCo sweep skipped: {error}")
    floor = np.finfo(float).eps * np.abs(trajectory(np.linspace(0, DURATION, 11)).position).max()
    rows = [
        [name, f"{dt:.0e}", f"{error:.2e}", f"{error / floor:.1e}", f"{cost * 1e6:,.1f}"]
        for name, dt, error, cost in points
    ]
    text = table(
        ["simulator", "dt (s)", "max position error (m)", "error / floor", "cost per simulated ms (us)"],
        rows,
        right={1, 2, 3, 4},
    )
    text += (
        f"\n(Sec. IV over {DURATION} s, forces from our inverse dynamics; floor = double precision of the position, "
        f"eps |p| = {floor:.1e} m; MuJoCo's forces held over each step at its midpoint)"
    )
    if report is not None:
        text += "\n" + equal_accuracy(report, step_costs["rk4"])
    return text, points, report


def equal_accuracy(report: dict, our_rk4_step: float) -> str:
    """MuJoCo's cost of a simulated millisecond at the accuracy of our RK4 at 1 ms, and the ratio."""
    ours = our_rk4_step * 1e6  # us: one step is a simulated millisecond
    target = report["target_position_error_m"]
    if report["target_reached"]:
        dt = report["needed_timestep"]
        mujoco = report["us_per_step_at_needed_timestep"] * 1e-3 / dt
        return (
            f"at our RK4's accuracy at 1 ms ({target:.1e} m) MuJoCo needs dt = {dt:.0e} s: {mujoco:,.0f} us per "
            f"simulated ms against our {ours:.1f} us, {mujoco / ours:,.0f} x ours"
        )
    best, fitted = report["selected"], report["fitted_timestep"]
    per_ms_best = best["mj_step_us"] * 1e-3 / best["timestep"]
    return (
        f"no listed MuJoCo timestep reaches our RK4's accuracy ({target:.1e} m); at its most accurate "
        f"({best['timestep']:.0e} s, {best['position_error_m']:.1e} m) MuJoCo costs {per_ms_best:,.0f} us per "
        f"simulated ms, >= {per_ms_best / ours:,.0f} x ours; the fitted error law needs dt = {fitted:.1e} s, "
        f"about {best['mj_step_us'] * 1e-3 / fitted / ours:,.0f} x ours"
    )


def plot(points: list, floor: float, title: str, path: Path) -> None:
    """Cost per simulated millisecond against accuracy, log-log, a line per simulator."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    styles = {
        "ours, rk4": ("tab:blue", "o"),
        "ours, semi-implicit": ("tab:green", "s"),
        "ours, paper-euler": ("tab:red", "^"),
        "MuJoCo, RK4": ("black", "D"),
    }
    figure = Figure(figsize=(10, 6.5))
    ax = figure.subplots()
    for name in dict.fromkeys(p[0] for p in points):
        rows = sorted((p for p in points if p[0] == name), key=lambda p: p[1])
        colour, marker = styles.get(name, ("tab:gray", "x"))
        errors = np.maximum([p[2] for p in rows], floor)
        costs = [p[3] * 1e6 for p in rows]
        ax.loglog(errors, costs, marker=marker, color=colour, label=name, lw=1.4, ms=6)
        for (_, dt, _, _), x, y in zip(rows, errors, costs):
            ax.annotate(
                f"{dt * 1e3:g} ms", (x, y), textcoords="offset points", xytext=(5, 4), fontsize="x-small", color=colour
            )
    ax.axvline(floor, color="0.45", ls=":", lw=1.0)
    ax.text(
        floor,
        ax.get_ylim()[1],
        f" double-precision floor of the position ({floor:.0e} m)",
        rotation=90,
        va="top",
        ha="right",
        fontsize="x-small",
        color="0.3",
    )
    ax.set(
        xlabel="max position error over Sec. IV, 0.5 s (m)",
        ylabel="wall time per simulated millisecond (\u00b5s)",
        title=title,
    )
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(title="dt next to each point; lower left is better", fontsize="small")
    FigureCanvasAgg(figure)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions and timesteps")
    parser.add_argument(
        "--png",
        type=Path,
        default=Path("out/bench/model_cost_accuracy.png"),
        help="the cost-against-accuracy plot (default: %(default)s)",
    )
    args = parser.parse_args()
    repeats = 300 if args.quick else 3000
    say = Progress(stream=sys.stderr)  # stdout holds the tables only
    measured = measured_when()
    print(f"Model benchmarks, measured {measured}; {versions()}\n", flush=True)

    platform = paper_platform()
    trajectory = PaperSectionIV(platform.home_position)
    sample = trajectory(0.5)
    costs, ours, _ = cost_table(platform, trajectory, sample, repeats, say)
    print(costs + "\n", flush=True)
    sweep, points, _ = accuracy_sweep(platform, trajectory, ours, args.quick, say)
    print(sweep, flush=True)
    floor = np.finfo(float).eps * np.abs(trajectory(np.linspace(0, DURATION, 11)).position).max()
    plot(
        points,
        floor,
        f"Cost against accuracy: the paper's Sec. IV example, {DURATION} s, forces from our inverse "
        f"dynamics\nmeasured {measured}",
        args.png,
    )
    print(f"\nwrote {args.png}", flush=True)
    say("done")


if __name__ == "__main__":
    main()
