"""A sweep's spec (YAML), checked and resolved into its runs.

    platform: my_platform.yaml        # the platform file (default: the paper's), relative to this file
    trajectory: section4              # section3, section4, quintic, a CSV file (the stewart-ros CSV
                                      # contract), or {name: quintic, duration: 0.8, target_position: [...],
                                      # target_orientation: [x, y, z, w], sample_period: 0.001}
    duration: 1.2                     # s (default: the trajectory's end)
    fixed: {kd: 60.0}                 # values every run takes
    grid:                             # every combination of these
      kp: [400.0, 900.0, 2500.0]
      payload.mass: [0.0, 0.5, 1.0]
    random:                           # n samples, each parameter drawn from its distribution
      n: 100
      sensor_position_noise: {uniform: [0.0, 1e-5]}
      plant.payload.mass: {normal: [0.5, 0.05]}
    seed: 7                           # root of the random samples and the sensors' noise
    metrics: [max_position_error, peak_force]     # default: all (stewart_ros.sweep.metrics.METRICS)
    settle_tolerance: {position: 1e-4, orientation: 1e-3}   # m, rad, of settling_time

Runs: every grid combination (the last key fastest) times every random sample: run i is combination
i // n, sample i % n (n = 1 without random:). Sample j, its seed index, takes the uniforms j K .. j K +
K - 1 of one PCG64 stream of SeedSequence(seed) (K its parameters; Sweep._draws), and its sensors'
noise comes from SeedSequence(seed).spawn(n)[j] (stewart_ros.sim.batch.run_seed): every grid point
sees the same n samples (common random numbers), and any run is made again alone.
Parameter names: stewart_ros.sweep.parameters.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from stewart_ros import csv_io
from stewart_ros.model.platform import Platform, PlatformError, default_platform_path, load_platform
from stewart_ros.model.rotations import quaternion_to_matrix
from stewart_ros.model.trajectories import BUILT_IN, SampledTrajectory, built_in_motion, sample_motion
from stewart_ros.sim.batch import run_seed
from stewart_ros.sweep.metrics import METRICS
from stewart_ros.sweep.parameters import Key, RunBuilder, SpecError, check_value, resolve_key

KEYS = ("platform", "trajectory", "duration", "fixed", "grid", "random", "seed", "metrics", "settle_tolerance")
DISTRIBUTIONS = ("uniform", "normal")
DEFAULT_TOLERANCE = {"position": 1e-4, "orientation": 1e-3}
_TRAJECTORY_OPTIONS = ("name", "duration", "target_position", "target_orientation", "sample_period")


@dataclasses.dataclass
class Sweep:
    """A checked spec: its platform and trajectory loaded, its keys resolved."""

    platform: Platform
    trajectory: SampledTrajectory
    reference_end: float  # s, where the desired motion ends (settling_time counts from there)
    duration: float  # s of each run
    fixed: dict[Key, Any]
    grid: list[tuple[Key, list]]
    random: list[tuple[Key, str, float, float]]  # key, distribution, its two numbers
    samples: int  # n of random: (1 without)
    seed: int
    metrics: list[str]
    settle_tolerance: tuple[float, float]  # m, rad
    resolved: dict  # what spec.yaml in the output says (and --resume compares)

    @property
    def combinations(self) -> int:
        return math.prod(len(values) for _, values in self.grid)

    @property
    def runs(self) -> int:
        return self.combinations * self.samples

    @property
    def keys(self) -> list[Key]:
        """The parameters of the table's columns, in the spec's order: fixed, grid, random."""
        return [*self.fixed, *(key for key, _ in self.grid), *(key for key, *_ in self.random)]

    def seed_index(self, run: int) -> int:
        return run % self.samples

    def noise_seed(self, run: int) -> np.random.SeedSequence:
        """The seed of run's sensors' noise: that of its sample j, SeedSequence(seed).spawn(n)[j]."""
        return run_seed(self.seed, self.seed_index(run))

    def values(self, run: int) -> dict[Key, Any]:
        """Run's parameter values by Key (SpecError for a random sample its parameter refuses)."""
        if not 0 <= run < self.runs:
            raise SpecError(f"run {run}: the sweep has runs 0 to {self.runs - 1}")
        return self.rows(run, run + 1)[0]

    def rows(self, start: int, stop: int) -> list[dict[Key, Any]]:
        """The parameter values of runs start .. stop - 1 (their random samples drawn together)."""
        samples = {}
        if self.random:
            wanted = sorted({run % self.samples for run in range(start, stop)})
            for first, last in _segments(wanted):
                for j, drawn in zip(range(first, last + 1), self._draws(first, last + 1 - first)):
                    samples[j] = drawn
        out = []
        for run in range(start, stop):
            values = dict(self.fixed)
            combination, sample = divmod(run, self.samples)
            for key, choices in reversed(self.grid):
                combination, k = divmod(combination, len(choices))
                values[key] = choices[k]
            for (key, *_), drawn in zip(self.random, samples.get(sample, ())):
                try:
                    values[key] = check_value(key, float(drawn))
                except SpecError as error:
                    raise SpecError(
                        f"random: run {run} (sample {sample}) drew {key.text} = {float(drawn)!r}: {error}"
                    ) from None
            out.append({key: values[key] for key in self.keys})
        return out

    def _draws(self, first: int, count: int) -> np.ndarray:
        """Samples first .. first + count - 1 of the random block, (count, its parameters): sample j is
        outputs j K .. j K + K - 1 of PCG64(SeedSequence(seed)) as uniforms u in (0, 1), K the number of
        parameters, in the spec's order; a parameter's value is low + (high - low) u (uniform) or
        mean + sigma Phi^-1(u) (normal). So any sample is drawn alone, by jumping the stream to it."""
        from scipy.special import ndtri

        width = len(self.random)
        bits = np.random.PCG64(np.random.SeedSequence(self.seed))
        bits.advance(first * width)
        u = np.random.Generator(bits).random((count, width))
        u[u == 0.0] = 2.0**-54  # Phi^-1(0) would be -inf
        out = np.empty_like(u)
        for k, (_, distribution, a, b) in enumerate(self.random):
            out[:, k] = a + (b - a) * u[:, k] if distribution == "uniform" else a + b * ndtri(u[:, k])
        return out


def _segments(indices: list[int]) -> list[tuple[int, int]]:
    """Runs of consecutive numbers in sorted ``indices``, as (first, last)."""
    segments = []
    for index in indices:
        if segments and index == segments[-1][1] + 1:
            segments[-1] = (segments[-1][0], index)
        else:
            segments.append((index, index))
    return segments


class _SpecLoader(yaml.SafeLoader):
    """YAML 1.1's safe loader, with YAML 1.2's floats: 1e-5 (no dot) is a number, not the string PyYAML
    makes of it (a noise of 1e-5 is how anyone writes it)."""


_SpecLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"^[-+]?(?:[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?|[0-9][0-9_]*[eE][-+]?[0-9]+|\.[0-9_]+(?:[eE][-+]?[0-9]+)?"
        r"|\.(?:inf|Inf|INF))$|^\.(?:nan|NaN|NAN)$"
    ),
    list("-+0123456789."),
)


def load(path: str | Path) -> Sweep:
    """The Sweep of a spec file; SpecError (naming the key) or PlatformError for what is wrong."""
    path = Path(path)
    try:
        document = yaml.load(path.read_text(), Loader=_SpecLoader)
    except OSError as error:
        raise SpecError(f"{path}: cannot read the spec: {error.strerror}") from None
    except yaml.YAMLError as error:
        raise SpecError(f"{path}: not valid YAML: {error}") from None
    try:
        return resolve(document, path.resolve().parent)
    except (SpecError, PlatformError, csv_io.CsvError) as error:
        raise SpecError(f"{path}: {error}") from None


def resolve(document, directory: Path) -> Sweep:
    """The Sweep of a spec's mapping, files relative to ``directory``."""
    if not isinstance(document, dict):
        raise SpecError(f"expected a mapping of {', '.join(KEYS)}, got {type(document).__name__}")
    unknown = sorted(set(document) - set(KEYS))
    if unknown:
        raise SpecError(f"unknown key(s) {', '.join(map(str, unknown))}; expected {', '.join(KEYS)}")
    platform_path = Path(directory, document["platform"]) if document.get("platform") else default_platform_path()
    platform = load_platform(platform_path)
    trajectory, reference_end, described = _trajectory(document.get("trajectory", "section4"), platform, directory)
    duration = document.get("duration", reference_end)
    if (
        isinstance(duration, bool)
        or not isinstance(duration, (int, float))
        or not (math.isfinite(duration) and duration > 0)
    ):
        raise SpecError(f"duration: expected a positive number of seconds, got {duration!r}")
    seed = document.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"seed: expected a whole number >= 0, got {seed!r}")
    fixed = {key: _checked(key, value, "fixed") for key, value in _mapping(document, "fixed").items()}
    grid = []
    for key, values in _mapping(document, "grid").items():
        if not isinstance(values, list) or not values:
            raise SpecError(
                f"grid: {key.text}: expected a non-empty list of values, got {values!r}"
                if isinstance(values, list)
                else f"grid: {key.text}: expected a list of values, got {values!r}"
            )
        grid.append((key, [_checked(key, value, "grid") for value in values]))
    samples, random = 1, []
    if "random" in document:
        samples, random = _random(document["random"])
    taken: dict[str, str] = {}
    for section, keys in (("fixed", fixed), ("grid", [k for k, _ in grid]), ("random", [k for k, *_ in random])):
        for key in keys:
            if key.text in taken:
                raise SpecError(f"{section}: {key.text} is in {taken[key.text]} too: give each parameter once")
            taken[key.text] = section
    metrics = document.get("metrics", list(METRICS))
    if isinstance(metrics, str):
        metrics = [metrics]
    if not isinstance(metrics, list) or not metrics or not all(isinstance(m, str) for m in metrics):
        raise SpecError(f"metrics: expected a list of names ({', '.join(METRICS)}), got {metrics!r}")
    wrong = [m for m in metrics if m not in METRICS]
    if wrong:
        raise SpecError(f"metrics: unknown {', '.join(wrong)}; expected some of {', '.join(METRICS)}")
    tolerance = dict(DEFAULT_TOLERANCE)
    given = document.get("settle_tolerance", {})
    if not isinstance(given, dict) or set(given) - set(tolerance):
        raise SpecError(f"settle_tolerance: expected {{position: m, orientation: rad}}, got {given!r}")
    for name, value in given.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise SpecError(f"settle_tolerance: {name}: expected a positive number, got {value!r}")
        tolerance[name] = float(value)
    sweep = Sweep(
        platform,
        trajectory,
        reference_end,
        float(duration),
        fixed,
        grid,
        random,
        samples,
        seed,
        list(dict.fromkeys(metrics)),
        (tolerance["position"], tolerance["orientation"]),
        {},
    )
    if sweep.runs == 0:
        raise SpecError("the sweep has no runs")
    _check_first_run(sweep)
    sweep.resolved = {
        "platform": {"file": str(Path(platform_path).resolve()), "sha1": _sha1(Path(platform_path))},
        "trajectory": described,
        "duration": sweep.duration,
        "fixed": {key.text: value for key, value in fixed.items()},
        "grid": {key.text: values for key, values in grid},
        "random": {"n": samples, **{key.text: {distribution: [a, b]} for key, distribution, a, b in random}}
        if random
        else {},
        "seed": seed,
        "metrics": sweep.metrics,
        "settle_tolerance": {"position": sweep.settle_tolerance[0], "orientation": sweep.settle_tolerance[1]},
        "runs": sweep.runs,
    }
    return sweep


def _sha1(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()


def _mapping(document: dict, section: str) -> dict[Key, Any]:
    value = document.get(section, {})
    if not isinstance(value, dict):
        raise SpecError(f"{section}: expected a mapping of parameter names to values, got {value!r}")
    keys = {}
    for name, item in value.items():
        try:
            keys[resolve_key(name)] = item
        except SpecError as error:
            raise SpecError(f"{section}: {error}") from None
    return keys


def _checked(key: Key, value, section: str):
    try:
        return check_value(key, value)
    except SpecError as error:
        raise SpecError(f"{section}: {error}") from None


def _random(block) -> tuple[int, list]:
    if not isinstance(block, dict) or "n" not in block:
        raise SpecError(f"random: expected a mapping with n (the number of samples) and the parameters, got {block!r}")
    n = block["n"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SpecError(f"random: n: expected a whole number >= 1, got {n!r}")
    random = []
    for key, law in _mapping({"random": {k: v for k, v in block.items() if k != "n"}}, "random").items():
        if not key.scalar:
            raise SpecError(f"random: {key.text}: not a number: draw its elements (e.g. {key.text}.0) instead")
        if not (isinstance(law, dict) and len(law) == 1 and next(iter(law)) in DISTRIBUTIONS):
            raise SpecError(
                f"random: {key.text}: expected {{uniform: [low, high]}} or {{normal: [mean, sigma]}}, got {law!r}"
            )
        ((distribution, pair),) = law.items()
        if not (
            isinstance(pair, list)
            and len(pair) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pair)
        ):
            raise SpecError(f"random: {key.text}: {distribution}: expected two finite numbers, got {pair!r}")
        a, b = (float(v) for v in pair)
        if distribution == "uniform":
            if a > b:
                raise SpecError(f"random: {key.text}: uniform: low {a!r} above high {b!r}")
            _checked(key, a, "random")  # the bounds of the range are values of the parameter
            _checked(key, b, "random")
        else:
            if b < 0:
                raise SpecError(f"random: {key.text}: normal: sigma must not be negative, got {b!r}")
            _checked(key, a, "random")
        random.append((key, distribution, a, b))
    if not random:
        raise SpecError("random: no parameters to draw")
    return n, random


def _trajectory(given, platform: Platform, directory: Path) -> tuple[SampledTrajectory, float, Any]:
    """(trajectory, its end s, its description for spec.yaml), as the trajectory publisher makes it."""
    if isinstance(given, str) and given.endswith(".csv"):
        path = Path(directory, given)
        times, sample = csv_io.read_trajectory(path)
        if times[0] < 0.0:
            raise SpecError(f"trajectory: {path}: starts before t = 0 ({times[0]!r})")
        trajectory = SampledTrajectory(times, *sample)
        return trajectory, trajectory.end_time, {"file": str(path.resolve()), "sha1": _sha1(path)}
    options = {"name": given} if isinstance(given, str) else given
    if not isinstance(options, dict) or set(options) - set(_TRAJECTORY_OPTIONS) or "name" not in options:
        raise SpecError(
            f"trajectory: expected one of {', '.join(BUILT_IN)}, a CSV file, or a mapping of "
            f"{', '.join(_TRAJECTORY_OPTIONS)} (name required), got {given!r}"
        )
    options = {"duration": 1.0, "sample_period": 0.001, **options}
    for name in ("duration", "sample_period"):
        value = options[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise SpecError(f"trajectory: {name}: expected a positive number of seconds, got {value!r}")
    rotation = None
    if "target_orientation" in options:
        quaternion = np.asarray(options["target_orientation"], dtype=float)
        if quaternion.shape != (4,) or not math.isclose(np.linalg.norm(quaternion), 1.0, abs_tol=1e-6):
            raise SpecError(
                f"trajectory: target_orientation: expected a unit quaternion [x, y, z, w], got {options['target_orientation']!r}"
            )
        rotation = quaternion_to_matrix(quaternion[[3, 0, 1, 2]])
    try:
        motion, end = built_in_motion(
            options["name"],
            platform.home_position,
            float(options["duration"]),
            options.get("target_position"),
            rotation,
        )
    except ValueError as error:
        raise SpecError(str(error)) from None
    times, sample = sample_motion(motion, end, float(options["sample_period"]))
    return SampledTrajectory(times, *sample), end, {key: options[key] for key in _TRAJECTORY_OPTIONS if key in options}


def _check_first_run(sweep: Sweep) -> None:
    """Run 0's inputs and the values of each grid key on its own: what a bad combination or value of the
    spec shows first, before any run."""
    builder = RunBuilder(sweep.platform)
    first = sweep.values(0)
    try:
        builder.build(first)
    except (PlatformError, ValueError) as error:
        raise SpecError(f"run 0 ({_describe(first)}): {error}") from None
    for key, choices in sweep.grid:
        for value in choices[1:]:
            try:
                builder.build({**first, key: value})
            except (PlatformError, ValueError) as error:
                raise SpecError(f"grid: {key.text} = {value!r}: {error}") from None


def _describe(values: dict[Key, Any]) -> str:
    return ", ".join(f"{key.text} = {value!r}" for key, value in values.items()) or "no parameters"
