"""Record the golden traces (test/data/golden/*.npz) that test/test_golden.py and test/test_ros_golden.py
compare the code against, bit for bit. See test/support/golden.py for what each trace holds.

    .venv/bin/python tools/record_golden.py             # every trace
    .venv/bin/python tools/record_golden.py --offline   # only stewart_ros.simulate, the core and the model
    .venv/bin/python tools/record_golden.py NAME ...    # the traces named

Record them only on purpose, on a commit whose behaviour is the reference (a change that is meant to
change the numbers, with the reason in its commit message): the traces are what a refactor must
reproduce, so recording them after a refactor would prove nothing. Each case is run twice and must
give the same numbers both times; each lockstep run must be complete (every state from 0 to 1 s,
every command) before it is written.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "test"))

# The ROS environment the tests run in (test/conftest.py): a domain of this run's own, loopback discovery.
os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 101)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_LOG_DIR", str(REPO / ".test_artifacts" / "ros_log"))

import numpy as np  # noqa: E402

from support import golden  # noqa: E402


def record_offline(name: str) -> dict[str, np.ndarray]:
    first, second = golden.OFFLINE[name](), golden.OFFLINE[name]()
    if golden.differences(first, second):
        raise SystemExit(f"{name}: two runs differ, not recorded: {golden.differences(first, second)}")
    return first


def record_lockstep(name: str, log_dir: Path) -> dict[str, np.ndarray]:
    from ros_helpers import warm_numba_cache

    warm_numba_cache()
    runs = []
    for attempt in range(2):
        recording = golden.run_lockstep(name, log_dir / f"{name}_{attempt}")
        stamps = sorted(recording.states)
        expected = list(range(0, golden.END_NS + 1, golden.MS))
        if stamps != expected or len(recording.forces) < golden.FORCES or recording.resent_differ:
            raise SystemExit(
                f"{name}: incomplete run ({len(stamps)} of {len(expected)} states, {len(recording.forces)} "
                f"commands, re-sent states that differ: {recording.resent_differ[:5]}); run it again"
            )
        if recording.desired and sorted(recording.desired) != expected:
            raise SystemExit(f"{name}: {len(recording.desired)} of {len(expected)} desired poses; run it again")
        runs.append(golden.recording_arrays(recording))
    if golden.differences(runs[0], runs[1]):
        raise SystemExit(f"{name}: two runs differ, not recorded: {golden.differences(runs[0], runs[1])}")
    arrays = runs[0]
    if not golden.LOCKSTEP[name][1]:  # no actuator model: the effort a state reports is the command that led to it
        effort = arrays["states"][1:, -6:]
        if not np.array_equal(effort, arrays["forces"]):
            raise SystemExit(f"{name}: leg_forces are not the efforts of the states that follow them")
    return arrays


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "names", nargs="*", help=f"traces to record (default: all): {', '.join([*golden.OFFLINE, *golden.LOCKSTEP])}"
    )
    parser.add_argument("--offline", action="store_true", help="only the traces that need no ROS")
    args = parser.parse_args(argv)
    names = args.names or [*golden.OFFLINE, *([] if args.offline else golden.LOCKSTEP)]
    unknown = [n for n in names if n not in golden.OFFLINE and n not in golden.LOCKSTEP]
    if unknown:
        parser.error(f"unknown trace(s) {', '.join(unknown)}")
    with tempfile.TemporaryDirectory(prefix="golden_") as logs:
        for name in names:
            started = time.monotonic()
            arrays = record_offline(name) if name in golden.OFFLINE else record_lockstep(name, Path(logs))
            path = golden.save(name, arrays)
            print(
                f"{path.relative_to(REPO)}: {len(arrays)} arrays, {path.stat().st_size / 1024:.0f} KiB "
                f"({time.monotonic() - started:.1f} s)"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
