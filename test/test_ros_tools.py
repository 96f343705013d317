"""ROS tests (real DDS, node processes): the `stewart-ros topic | param | service | diagnostics` verbs
that stand in for the ros2 CLI in a pip installation, against a running simulator, as a user runs
them (the console script, its exit code and output).

Oracles: the test's own rclpy subscriptions and service calls (not the verbs under test), the
contract (msg_docs/README.md: the home pose, frames, QoS, the ~/reset service and parameters), and
the physics for the wrench (a +x push moves the held platform towards +x).

One simulator for the module: realtime at half speed with its in-process controller (the platform
is held without a second node), states at 100 Hz of simulation time, so 50 Hz of wall time.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter

from stewart_ros.apps import cli
from stewart_ros.model.platform import paper_platform

from ros_helpers import (
    BIN,
    STARTUP_TIMEOUT,
    Processes,
    RosSession,
    TopicLog,
    pose_arrays,
    run_command,
    run_commands,
    statuses,
    wait_for_status,
    warm_numba_cache,
)

STATUS = "simulator: state"
STEWART_ROS = BIN / "stewart-ros"
RATE_HZ = 50.0  # publish_rate 100 Hz of simulation time at real_time_factor 0.5


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    """The simulator and this test's own observer of it (RosSession), for the module."""
    warm_numba_cache()
    processes = Processes(tmp_path_factory.mktemp("tools"))
    ros = RosSession()
    observer = ros.node("tools_observer")
    poses = TopicLog(observer, PoseStamped, "platform/pose")
    diagnostics = TopicLog(observer, DiagnosticArray, "/diagnostics")
    parameters = observer.create_client(GetParameters, "simulator/get_parameters")
    set_parameters = observer.create_client(SetParameters, "simulator/set_parameters")
    wrenches = observer.create_publisher(WrenchStamped, "platform/wrench", 10)
    ros.add(observer)
    processes.start(
        "simulator",
        {"controller": "computed_torque", "real_time_factor": 0.5, "publish_rate": 100.0, "viewer_rate": 0.0},
    )
    try:
        poses.wait_for(timeout=STARTUP_TIMEOUT, what="the simulator's state")
        yield dict(
            ros=ros,
            observer=observer,
            poses=poses,
            diagnostics=diagnostics,
            parameters=parameters,
            set_parameters=set_parameters,
            wrenches=wrenches,
            processes=processes,
        )
    finally:
        processes.close()
        ros.close()


def _run(*args, timeout: float = 60.0):
    code, out, err, _ = run_command([STEWART_ROS, *args], timeout=timeout)
    return code, out, err


def test_echo_hz_and_list_show_the_contract_topics(system):
    results = run_commands(
        {
            "pose": [STEWART_ROS, "topic", "echo", "platform/pose", "--once"],
            "urdf": [STEWART_ROS, "topic", "echo", "robot_description", "--once"],  # transient local: still there
            "legs": [STEWART_ROS, "topic", "echo", "joint_states", "--once", "--field", "position"],
            "hz": [STEWART_ROS, "topic", "hz", "platform/pose", "--duration", "4"],
            "list": [
                STEWART_ROS,
                "topic",
                "list",
                "-t",
                "--spin-time",
                "5",
            ],  # beside hz's 4 s: discovery on a loaded machine
        }
    )
    for name, (code, out, err, _) in results.items():
        assert code == 0, (name, out, err, system["processes"].describe())
    home = paper_platform().home_position
    pose = yaml.safe_load(results["pose"][1].split("---")[0])
    assert pose["header"]["frame_id"] == "base"
    position = pose["pose"]["position"]
    np.testing.assert_allclose([position["x"], position["y"], position["z"]], home, atol=1e-4)  # held at home
    urdf = yaml.safe_load(results["urdf"][1].split("---")[0])["data"]
    assert urdf.startswith("<?xml") and "<robot" in urdf and 'name="leg_1"' in urdf
    legs = yaml.safe_load(results["legs"][1].split("---")[0])
    assert len(legs) == 6 and all(0.27 < length < 0.42 for length in legs)  # within the stroke (platform file)
    rates = [float(line.split(":")[1]) for line in results["hz"][1].splitlines() if line.startswith("average rate:")]
    assert rates, results["hz"][1]
    assert 0.6 * RATE_HZ < rates[-1] < 1.4 * RATE_HZ, results["hz"][1]  # a wrong count or unit is 2x or 1000x off
    listed = results["list"][1].splitlines()
    assert (
        "/platform/pose [geometry_msgs/msg/PoseStamped]" in listed
        and "/joint_states [sensor_msgs/msg/JointState]" in listed
    )


def test_pub_applies_a_wrench_and_diagnostics_reports_it(system):
    poses, log = system["poses"], system["diagnostics"]
    start = len(poses)
    code, out, err = _run(
        "topic",
        "pub",
        "--once",
        "platform/wrench",
        "geometry_msgs/msg/WrenchStamped",
        "{header: {frame_id: base}, wrench: {force: {x: 5.0}}}",
    )
    assert code == 0 and "publishing #1" in out, (out, err)
    # The platform, held at home by computed torque that does not know the push, moves along +x.
    home = paper_platform().home_position
    poses.wait_for(lambda m: pose_arrays(m)[0][0] - home[0] > 0.5e-3, timeout=30.0, start=start, what="a push along +x")
    code, out, err = _run("diagnostics", "--once", "--keys", "wrench")
    assert code == 0, err
    reported = wait_for_status(log, STATUS, lambda s: s.values.get("wrenches_received") == "1", what="the wrench")
    assert reported.values["wrench"] == "[5.0, 0.0, 0.0, 0.0, 0.0, 0.0] in base"  # the node's report, heard by the test
    assert f"{STATUS} [" in out and "    wrench: [5.0, 0.0, 0.0, 0.0, 0.0, 0.0] in base" in out, out
    assert "    mode:" not in out  # --keys: only the values asked for
    system["wrenches"].publish(WrenchStamped())  # no wrench for the tests after this one


def test_param_get_and_set_as_ros2_param(system):
    ros, client = system["ros"], system["parameters"]
    results = run_commands(
        {
            "get": [STEWART_ROS, "param", "get", "simulator", "kp"],
            "read-only": [STEWART_ROS, "param", "set", "simulator", "mode", "lockstep"],
        }
    )
    code, out, err, _ = results["get"]
    assert (code, out.strip()) == (0, "Double value is: 2500.0"), err  # the contract's default
    code, out, err, _ = results["read-only"]
    assert code == 1 and "read-only" in out, (out, err)
    code, out, err = _run("param", "set", "simulator", "kp", "400")  # an integer for a double, as ros2 param set
    assert (code, out.strip()) == (0, "Set parameter successful"), err
    assert ros.call(client, GetParameters.Request(names=["kp"])).values[0].double_value == 400.0
    ros.call(
        system["set_parameters"], SetParameters.Request(parameters=[Parameter("kp", value=2500.0).to_parameter_msg()])
    )


def test_service_call_resets_the_simulator(system):
    code, out, err = _run("service", "call", "/simulator/reset", "std_srvs/srv/Trigger")
    assert code == 0, err
    response = yaml.safe_load(out.split("response:", 1)[1])
    assert response == {"success": True, "message": "reset to the initial pose at rest"}, out  # the node's answer
    assert "reset to the initial pose at rest" in system["processes"].started[0].output()


def test_pub_streams_setpoints_that_the_controller_follows(system):
    """A stream of poses on platform/pose_setpoint (zero stamps: the time of receipt, msg_docs), 5 mm
    above home: the simulator's in-process controller takes the platform there."""
    poses = system["poses"]
    start = len(poses)
    # 2 s of setpoints: the simulator's side may match this publisher a while after this side has seen
    # its subscription (discovery takes up to 3 s here), and what it gets before that is lost.
    code, out, err = _run(
        "topic",
        "pub",
        "-t",
        "100",
        "-r",
        "50",
        "platform/pose_setpoint",
        "geometry_msgs/msg/PoseStamped",
        "{header: {frame_id: base}, pose: {position: {z: 0.3875}, orientation: {w: 1.0}}}",
    )
    assert code == 0 and "publishing #100:" in out and "publishing #101" not in out, (out, err)
    target = paper_platform().home_position + [0.0, 0.0, 0.005]
    try:
        poses.wait_for(
            lambda m: np.allclose(pose_arrays(m)[0], target, atol=1e-4),
            timeout=30.0,
            start=start,
            what="the platform at the setpoint",
        )
    except AssertionError as error:
        said = statuses(system["diagnostics"], STATUS)[-1:]
        raise AssertionError(
            f"{error}; last pose {pose_arrays(poses.latest())[0]}, the simulator's last status "
            f"{said}\n{out}\n{system['processes'].describe()}"
        ) from None


@pytest.mark.parametrize(
    "args, says",
    [
        (["topic", "pub", "--once", "platform/wrench", "geometry_msgs/msg/NoSuchMessage"], "unknown type"),
        (
            [
                "topic",
                "pub",
                "--once",
                "platform/wrench",
                "geometry_msgs/msg/WrenchStamped",
                "{wrench: {forc: {x: 1.0}}}",
            ],
            "wrench.forc: Wrench has no such field",
        ),
        (
            [
                "topic",
                "pub",
                "--once",
                "platform/wrench",
                "geometry_msgs/msg/WrenchStamped",
                "{wrench: {force: {x: fast}}}",
            ],
            "wrench.force.x: expected a number",
        ),
        (["topic", "pub", "--once", "platform/wrench", "geometry_msgs/msg/PoseStamped"], "the contract's type is"),
        (["service", "call", "/simulator/reset", "std_srvs/msg/Header"], "unknown type"),
    ],
)
def test_bad_input_to_the_verbs_is_refused_with_exit_2(args, says, capsys):
    """Checked before any ROS graph is joined: in this process, no node needed."""
    code = cli.main(args)
    err = capsys.readouterr().err
    assert code == 2 and says in err and "Traceback" not in err, err
