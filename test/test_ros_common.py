"""stewart_ros.ros.common.run: what every node's main does on SIGINT when its shutdown hangs."""

import signal
import subprocess
import sys
import textwrap
import time

HANGING_NODE = textwrap.dedent('''
    import time
    from rclpy.node import Node
    from stewart_ros.ros import common

    common.SHUTDOWN_WATCHDOG_S = 1.0

    class Hangs(Node):
        def __init__(self):
            super().__init__("hangs_on_stop")
            self.create_timer(0.05, lambda: print("spinning", flush=True))

        def stop(self):
            time.sleep(60.0)  # a flush or teardown that never returns

    raise SystemExit(common.run(Hangs, "hangs_on_stop", "test node", [], ["hangs_on_stop"]))
''')


def test_a_hung_shutdown_prints_every_stack_and_exits_1(tmp_path):
    script = tmp_path / "hangs.py"
    script.write_text(HANGING_NODE)
    process = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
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
    assert "in stop" in err and "Thread" in err, err  # where it hung, thread by thread
