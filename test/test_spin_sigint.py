"""nodes/common.spin: Ctrl-C is a shutdown request, never an exception in the middle of a callback.

A KeyboardInterrupt raised wherever the main thread happens to be can land inside rclpy's executor
(once: half-way through a Task's __init__, whose __del__ then printed a traceback). A node whose
timer callback keeps the main thread busy in Python is interrupted: the callback must run to its
end, and the node must exit 0 without a traceback.
"""
import os
import signal
import subprocess
import sys
import time

import pytest
from rosgraph import claim_domain, ros_env

pytestmark = pytest.mark.ros

DOMAIN = claim_domain()

SCRIPT = r"""
import atexit, sys, time
atexit.register(lambda: print("ATEXIT", flush=True))   # runs after spin's teardown, before Python resets signals
from rclpy.node import Node
from origami_arm_vs.nodes.common import spin

class Busy(Node):
    def __init__(self):
        super().__init__("busy_probe")
        self.create_timer(0.001, self.tick)
        self.ticks = 0
    def tick(self):
        try:
            t_end = time.monotonic() + 0.05
            while time.monotonic() < t_end:   # the main thread is in Python bytecode almost always
                pass
            self.ticks += 1
            if self.ticks == 5:
                print("READY", flush=True)
        except KeyboardInterrupt:
            print("INTERRUPTED IN CALLBACK", flush=True)
            raise

sys.exit(spin(Busy))
"""


def _run_and_interrupt(n_sigint: int, executor: str = "single"):
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT], env=ros_env(DOMAIN, ORIGAMI_ARM_VS_EXECUTOR=executor),
                            stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 20.0
        line = ""
        while time.monotonic() < deadline and "READY" not in line:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                break
        assert "READY" in line, line
        for _ in range(n_sigint):
            os.kill(proc.pid, signal.SIGINT)
            time.sleep(0.02)
        out, _ = proc.communicate(timeout=10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5.0)
    return proc.returncode, out


@pytest.mark.parametrize("executor", ["events", "single"])
def test_ctrl_c_lets_a_busy_callback_finish_and_exits_cleanly(executor):
    # Where the old KeyboardInterrupt landed was chance (in the callback in about 1 run of 3), so
    # three runs; with either executor make_executor can give.
    for _ in range(3):
        rc, out = _run_and_interrupt(1, executor)
        assert rc == 0, out
        assert "INTERRUPTED IN CALLBACK" not in out and "Traceback" not in out, out


def test_a_second_ctrl_c_does_not_break_the_teardown():
    """A second Ctrl-C 20 ms later, as an impatient user gives. If it arrives once Python is
    finalizing (teardown and atexit done, default handlers back), the process ends at once with
    -2; before that it is one more shutdown request."""
    for _ in range(3):
        rc, out = _run_and_interrupt(2)
        assert rc == 0 or (rc == -signal.SIGINT and "ATEXIT" in out), (rc, out)
        assert "INTERRUPTED IN CALLBACK" not in out and "Traceback" not in out, out


def test_make_executor_gives_the_executor_asked_for():
    import rclpy

    from origami_arm_vs.nodes.common import make_executor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    try:
        names = {}
        for choice in ("events", "single"):
            ex = make_executor(choice, context=ctx)
            names[choice] = type(ex).__name__
            ex.shutdown(timeout_sec=1.0)
    finally:
        rclpy.try_shutdown(context=ctx)
    assert names == {"events": "EventsExecutor", "single": "SingleThreadedExecutor"}, names


def test_an_unknown_executor_ends_the_node_with_one_line():
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=ros_env(DOMAIN, ORIGAMI_ARM_VS_EXECUTOR="multi"),
                          capture_output=True, text=True, timeout=30.0)
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "ORIGAMI_ARM_VS_EXECUTOR='multi'" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
