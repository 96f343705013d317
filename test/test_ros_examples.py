"""ROS tests (real DDS, node processes): the controllers of examples/, written from the contract alone,
run as a user runs them (``python examples/NAME.py``) against the lockstep simulator. Each holds the
platform at home, takes a push (a 2 N, 0.05 s pulse on platform/wrench along +x) and recovers; and
ends with exit 0 on Ctrl-C or SIGTERM.

Oracles: the contract (msg_docs: the home pose, the wrench's frame and its hold for
wrench_timeout) and the physics (a +x push moves the platform towards +x before the feedback
brings it back), seen through the test's own subscription.
"""

from __future__ import annotations

import signal
import sys

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped

from stewart_ros.model.platform import paper_platform
from stewart_ros.model.rotations import rotation_angle_between
from stewart_ros.ros.conversions import quaternion_xyzw_to_matrix
from stewart_ros.ros.session import acknowledged

from ros_helpers import (
    PROMPT_EXIT_S,
    REPO_ROOT,
    STARTUP_TIMEOUT,
    NodeProcess,
    TopicLog,
    pose_arrays,
    stamp_ns,
    wait_for_graph,
    warm_numba_cache,
)

MS = 1_000_000  # ns
PUSH_N, PUSH_S = 2.0, 0.05


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels():
    warm_numba_cache()


@pytest.mark.parametrize(
    "example, stop",
    [("leg_space_pd.py", signal.SIGINT), ("pose_space_pd.py", signal.SIGTERM)],
    ids=["leg_space_pd-SIGINT", "pose_space_pd-SIGTERM"],
)
def test_an_example_controller_holds_the_platform_and_recovers_from_a_push(example, stop, ros, processes):
    home = paper_platform().home_position
    observer = ros.node("example_observer")
    poses = TopicLog(observer, PoseStamped, "platform/pose")
    wrenches = observer.create_publisher(WrenchStamped, "platform/wrench", 10)  # the contract's QoS: reliable, depth 10
    ros.add(observer)
    processes.start("simulator", {"mode": "lockstep", "wrench_timeout": PUSH_S, "viewer_rate": 0.0})
    poses.wait_for(timeout=STARTUP_TIMEOUT, what="the simulator's state at t = 0")
    controller = NodeProcess([sys.executable, REPO_ROOT / "examples" / example], processes.log_dir / f"{example}.log")
    processes.started.append(controller)  # stopped with the simulator, whatever happens here
    try:
        poses.wait_for(
            lambda m: stamp_ns(m.header.stamp) >= 300 * MS, 120.0, what=f"0.3 s of simulation under {example}"
        )
        wait_for_graph(
            observer, lambda n: wrenches.get_subscription_count() >= 1, "the simulator's wrench subscription", processes
        )
        pushed_at = stamp_ns(poses.latest().header.stamp)
        push = WrenchStamped()
        push.header.frame_id = "base"
        push.wrench.force.x = PUSH_N
        wrenches.publish(push)
        assert acknowledged(wrenches, 10.0)
        poses.wait_for(lambda m: stamp_ns(m.header.stamp) >= pushed_at + 1500 * MS, 120.0, what="1.5 s after the push")
    except AssertionError as error:
        raise AssertionError(f"{error}\n{controller.describe()}\n{processes.describe()}") from None
    by_stamp = {stamp_ns(m.header.stamp): pose_arrays(m) for m in poses.snapshot()}
    stamps = np.array(sorted(by_stamp))
    offset = np.array([by_stamp[t][0] - home for t in stamps])
    tilt = np.degrees([rotation_angle_between(np.eye(3), quaternion_xyzw_to_matrix(by_stamp[t][1])) for t in stamps])
    held = (stamps >= 100 * MS) & (stamps <= pushed_at)
    after = stamps > pushed_at
    settled = stamps >= pushed_at + 1000 * MS
    print(
        f"{example}: held to {np.abs(offset[held]).max() * 1e3:.2e} mm, pushed {offset[after, 0].max() * 1e3:.3f} mm "
        f"along x, after 1 s {np.abs(offset[settled]).max() * 1e3:.2e} mm, {tilt[settled].max():.2e} deg"
    )
    assert np.all(np.diff(stamps) == MS)  # one period per command: it answered every state once
    assert np.abs(offset[held]).max() < 1e-4 and tilt[held].max() < 0.01  # holds home to 0.1 mm, 0.01 deg
    assert offset[after, 0].max() > 3e-4  # the push moved it along +x ...
    assert np.abs(offset[settled]).max() < 5e-5 and tilt[settled].max() < 0.01  # ... and it came back
    code, seconds = controller.signal_and_wait(stop, timeout=15.0)  # Ctrl-C, or kill as the README's tour does
    assert code == 0 and seconds < PROMPT_EXIT_S, (code, seconds, controller.describe())
