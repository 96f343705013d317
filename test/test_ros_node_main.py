"""stewart_ros.ros.node_main.run: what every node's main does on SIGINT when its shutdown hangs."""

import signal
import subprocess
import sys
import textwrap
import time

import pytest

HANGING_NODE = textwrap.dedent("""
    import atexit
    import sys
    import time
    from rclpy.node import Node
    from stewart_ros.ros import node_main

    node_main.SHUTDOWN_WATCHDOG_S = 1.0

    class Hangs(Node):
        def __init__(self):
            super().__init__("hangs_on_stop")
            self.create_timer(0.05, lambda: print("spinning", flush=True))
            if sys.argv[1] == "at_exit":  # as Rerun's atexit flush would
                atexit.register(lambda: time.sleep(60.0))
            if sys.argv[1] == "in_callback":  # the executor never gets control back to see the stop
                self.create_timer(0.2, self.stuck)

        def stuck(self):
            print("stuck", flush=True)
            while True:
                time.sleep(0.01)

        def stop(self):
            if sys.argv[1] == "in_stop":  # a flush or teardown that never returns
                time.sleep(60.0)

    raise SystemExit(node_main.run(Hangs, "hangs_on_stop", "test node", [], ["hangs_on_stop"]))
""")


@pytest.mark.parametrize("where", ["in_stop", "at_exit"])
def test_a_hung_shutdown_prints_every_stack_and_exits_1(tmp_path, where):
    script = tmp_path / "hangs.py"
    script.write_text(HANGING_NODE)
    process = subprocess.Popen(
        [sys.executable, str(script), where], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert process.stdout.readline().strip() == "spinning", process.stderr.read()
        process.send_signal(signal.SIGINT)
        sent = time.monotonic()
        code = process.wait(timeout=30.0)
        seconds = time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
    err = process.stderr.read()
    assert code == 1, err
    assert 0.9 < seconds < 10.0, seconds  # the watchdog, not the 60 s sleep, ended it
    assert "Thread" in err and ("in stop" if where == "in_stop" else "in <lambda>") in err, err  # where it hung


def test_a_node_stuck_in_a_callback_says_where_before_it_is_killed(tmp_path):
    """No watchdog can start when the main thread never leaves a callback; SIGUSR1 (what
    kill_with_stacks sends before SIGKILL) still gets every stack into the log."""
    from stewart_ros.processes import kill_with_stacks

    script = tmp_path / "hangs.py"
    script.write_text(HANGING_NODE)
    process = subprocess.Popen(
        [sys.executable, str(script), "in_callback"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        lines = iter(process.stdout.readline, "")
        assert "stuck" in (line.strip() for line in lines), process.stderr.read()  # inside the callback now
        process.send_signal(signal.SIGINT)
        with pytest.raises(subprocess.TimeoutExpired):
            process.wait(timeout=3.0)  # past the 1 s watchdog: it never got armed
        assert kill_with_stacks(process) == -signal.SIGKILL
    finally:
        if process.poll() is None:
            process.kill()
    err = process.stderr.read()
    assert "most recent call first" in err and "in stuck" in err, err


@pytest.mark.parametrize(
    "argv0, shown",
    [
        ("/ws/install/stewart_ros/lib/stewart_ros/simulator", "ros2 run stewart_ros simulator"),  # what ros2 run starts
        (".venv/bin/simulator", ".venv/bin/simulator"),  # as typed
        ("/no/such/venv/bin/simulator", "/no/such/venv/bin/simulator"),  # not what PATH finds
        ("/src/stewart_ros/ros/simulator_node.py", "python -m stewart_ros.ros.simulator_node"),  # python -m
    ],
)
def test_the_usage_line_shows_the_program_as_it_was_started(argv0, shown):
    from stewart_ros.ros.node_main import program_name

    assert program_name(argv0, "simulator") == shown
