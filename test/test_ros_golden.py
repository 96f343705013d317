"""The golden traces of lockstep over ROS (test/support/golden.py), reproduced bit for bit: the simulator
node in lockstep with the inverse-dynamics node as processes (plain, and with a payload, friction,
actuator lag, sensor noise and an external wrench), and with its in-process controller, on the
trajectory_publisher's Section IV. Compared is what a subscriber receives: the float fields of
platform/pose, platform/twist, joint_states and leg_forces (and platform/desired_pose in process). The
oracle is the recorded behaviour of an earlier commit (named in each trace), not this code.

Every state the recorder receives must equal the trace's of its stamp, and the commands the trace's in
order. A message the recorder's subscription misses on a loaded machine is a gap, not a difference: at
least half of the states (with the first and the last) and of the commands (with the last) must be
there, and none may differ.
"""

from __future__ import annotations

import numpy as np
import pytest

from ros_helpers import warm_numba_cache
from support import golden


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels():
    warm_numba_cache()  # node processes then load the kernels instead of compiling them in a callback


def _by_stamp(
    stamps: np.ndarray, rows: np.ndarray, received: dict[int, np.ndarray], what: str
) -> dict[str, np.ndarray]:
    """The golden rows and the received ones at the stamps received (all of them golden stamps)."""
    golden_stamps = set(stamps.tolist())
    extra = sorted(set(received) - golden_stamps)
    assert not extra, f"{what}: stamps not in the golden trace: {extra[:5]}"
    seen = sorted(received)
    assert len(seen) >= 0.5 * len(stamps) and seen[0] == stamps[0] and seen[-1] == stamps[-1], (
        f"{what}: {len(seen)} of {len(stamps)} stamps received, from {seen[:1]} to {seen[-1:]}"
    )
    index = np.searchsorted(stamps, seen)
    return {f"{what}_expected": rows[index], f"{what}_received": np.array([received[t] for t in seen])}


@pytest.mark.parametrize("name", sorted(golden.LOCKSTEP))
def test_lockstep_reproduces_the_golden_trace(name, tmp_path):
    expected, meta = golden.load(name)
    recording = golden.run_lockstep(name, tmp_path)
    assert not recording.resent_differ, f"a re-sent state differs from the first at {recording.resent_differ[:5]}"
    pairs = _by_stamp(expected["stamps"], expected["states"], recording.states, "states")
    if "desired" in expected:
        pairs.update(_by_stamp(expected["desired_stamps"], expected["desired"], recording.desired, "desired"))
    for what in ("states", "desired"):
        if f"{what}_expected" in pairs:
            lines = golden.unexplained_differences(
                name, {what: pairs[f"{what}_expected"]}, {what: pairs[f"{what}_received"]}, meta
            )
            assert not lines, f"{name} (golden commit {meta['commit']}, machine {meta['machine']}): {lines}"
    commands = expected["forces"]
    matched, last = golden.matched_in_order(recording.forces, commands, golden.rows_equal(meta))
    assert last == len(commands) - 1 and matched >= 0.5 * len(commands), (
        f"{name}: leg_forces differ from the golden trace's after {matched} of {len(commands)} matched in order "
        f"(the last at {last}; {len(recording.forces)} received)"
    )
