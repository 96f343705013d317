"""The CSV contract of the offline tools: one header row, comma separated, SI units.

* Trajectory files: ``t,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,ax,ay,az,alx,aly,alz`` — pose of the
  platform frame in the base frame (m, unit quaternion w-first), its linear and angular velocity
  (m/s, rad/s) and their derivatives (m/s^2, rad/s^2), all in the base frame.
* Force files: ``t,f1,f2,f3,f4,f5,f6`` — leg forces, N, + = extension.

Extra columns are allowed (and ignored on reading); the offline tools add leg lengths ``l1..l6``.
Errors name the file, the row (as a line number of the file) and the column. Files are written to a
temporary file and renamed, so a failed run never leaves a half-written output.
"""

from __future__ import annotations

import csv
import math
import os
import tempfile
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from stewart_ros.model.rotations import matrix_to_quaternion, quaternion_to_matrix
from stewart_ros.model.trajectories import TrajectorySample

TRAJECTORY_COLUMNS = (
    "t",
    "x",
    "y",
    "z",
    "qw",
    "qx",
    "qy",
    "qz",
    "vx",
    "vy",
    "vz",
    "wx",
    "wy",
    "wz",
    "ax",
    "ay",
    "az",
    "alx",
    "aly",
    "alz",
)
FORCE_COLUMNS = ("t", "f1", "f2", "f3", "f4", "f5", "f6")
LENGTH_COLUMNS = ("l1", "l2", "l3", "l4", "l5", "l6")
# A quaternion this close to unit norm is normalised; further off, the row is refused.
QUATERNION_NORM_TOLERANCE = 1e-6


class CsvError(ValueError):
    """A CSV file that breaks the contract; the message names the place."""


def read_columns(path: str | Path, columns: Sequence[str]) -> dict[str, np.ndarray]:
    """Read the named columns of a CSV file as float arrays; time ``t`` must strictly increase."""
    path = Path(path)
    try:
        # utf-8-sig: a byte-order mark (as spreadsheet programs write) is not part of the first name.
        with path.open(newline="", encoding="utf-8-sig") as handle:
            rows = list(csv.reader(handle))
        # Blank lines (an editor's trailing newline) carry no row.
        while rows and not any(field.strip() for field in rows[-1]):
            rows.pop()
    except OSError as error:
        raise CsvError(f"{path}: cannot read: {error.strerror}") from None
    except (UnicodeDecodeError, csv.Error) as error:
        raise CsvError(f"{path}: not a CSV text file: {error}") from None
    if not rows:
        raise CsvError(f"{path}: empty file, expected a header row with {','.join(columns)}")
    header = [name.strip() for name in rows[0]]
    missing = [name for name in columns if name not in header]
    if missing:
        separator = next((s for s in (";", "\t") if len(header) == 1 and s in header[0]), None)
        if separator is not None:  # a spreadsheet's export in a locale whose list separator is not a comma
            name = "semicolon" if separator == ";" else "tab"
            raise CsvError(
                f"{path}: line 1: the fields are {name}-separated; this format needs commas between "
                f"fields and a decimal point in numbers (header {','.join(columns)})"
            )
        raise CsvError(f"{path}: line 1: missing column(s) {', '.join(missing)}; expected {','.join(columns)}")
    duplicated = sorted({name for name in header if header.count(name) > 1 and name in columns})
    if duplicated:
        raise CsvError(f"{path}: line 1: duplicated column(s) {', '.join(duplicated)}")
    index = {name: header.index(name) for name in columns}
    data = {name: np.empty(len(rows) - 1) for name in columns}
    for row_number, row in enumerate(rows[1:]):
        line = row_number + 2
        if len(row) != len(header):
            raise CsvError(f"{path}: line {line}: {len(row)} fields, the header has {len(header)}")
        for name, column in index.items():
            text = row[column].strip()
            try:
                value = float(text)
            except ValueError:
                raise CsvError(f"{path}: line {line}, column {name}: not a number: {text!r}") from None
            if not math.isfinite(value):
                raise CsvError(f"{path}: line {line}, column {name}: not finite: {text!r}")
            data[name][row_number] = value
    if len(rows) < 2:
        raise CsvError(f"{path}: no data rows")
    if "t" in data:
        steps = np.diff(data["t"])
        bad = np.flatnonzero(steps <= 0)
        if bad.size:
            line = bad[0] + 3
            raise CsvError(
                f"{path}: line {line}, column t: time must strictly increase ({float(data['t'][bad[0] + 1])!r} "
                f"after {float(data['t'][bad[0]])!r})"
            )
    return data


def write_columns(path: str | Path, columns: Mapping[str, np.ndarray]) -> None:
    """Write equal-length columns atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    names = list(columns)
    table = np.column_stack([np.asarray(columns[name], dtype=float) for name in names])
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(descriptor, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(names)
            # repr() round-trips a float64 exactly.
            writer.writerows([[repr(float(value)) for value in row] for row in table])
        # mkstemp creates the file private (0600); the output should get the permissions any new file gets.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def read_trajectory(path: str | Path) -> tuple[np.ndarray, TrajectorySample]:
    """Times (s) and the trajectory samples of a trajectory CSV file."""
    data = read_columns(path, TRAJECTORY_COLUMNS)
    quaternions = np.column_stack([data[name] for name in ("qw", "qx", "qy", "qz")])
    norms = np.linalg.norm(quaternions, axis=1)
    far = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_NORM_TOLERANCE)
    if far.size:
        raise CsvError(f"{path}: line {far[0] + 2}, columns qw..qz: quaternion norm {float(norms[far[0]])!r} is not 1")
    stack = lambda *names: np.column_stack([data[name] for name in names])  # noqa: E731
    sample = TrajectorySample(
        stack("x", "y", "z"),
        quaternion_to_matrix(quaternions),
        stack("vx", "vy", "vz"),
        stack("wx", "wy", "wz"),
        stack("ax", "ay", "az"),
        stack("alx", "aly", "alz"),
    )
    return data["t"], sample


def trajectory_columns(times: np.ndarray, sample: TrajectorySample) -> dict[str, np.ndarray]:
    """The trajectory CSV columns of sampled motion (rotation matrices become w-first quaternions)."""
    quaternion = matrix_to_quaternion(sample.rotation)
    values = np.column_stack(
        [
            np.asarray(times)[:, None],
            sample.position,
            quaternion,
            sample.velocity,
            sample.angular_velocity,
            sample.acceleration,
            sample.angular_acceleration,
        ]
    )
    return {name: values[:, k] for k, name in enumerate(TRAJECTORY_COLUMNS)}


def read_forces(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and leg forces (N, shape (N, 6)) of a force CSV file."""
    data = read_columns(path, FORCE_COLUMNS)
    return data["t"], np.column_stack([data[name] for name in FORCE_COLUMNS[1:]])


def force_columns(times: np.ndarray, forces: np.ndarray) -> dict[str, np.ndarray]:
    columns = {"t": np.asarray(times)}
    columns.update({name: forces[:, k] for k, name in enumerate(FORCE_COLUMNS[1:])})
    return columns
