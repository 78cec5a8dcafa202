"""The launcher dies — killed outright or its terminal closed — and takes the node graph with it:
every node is gone within 3 s, the servo stops commanding motion within 1 s and its last word is
zero (runtime/lifeline.py, nodes/common.spin). And one Ctrl-C always ends a launch (issue 13):
three cycles in a row once the arm moves, and at points all through the start. Real launcher, real
node processes, real Fast DDS on loopback."""
import os
import pathlib
import shutil
import signal
import time

import numpy as np
import pytest
from rosgraph import Observer, alive_with, claim_domain, start_launcher, stop_group

pytestmark = pytest.mark.ros

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOMAIN = claim_domain()
# A SIGHUP is a graceful stop: the launcher forwards SIGINT and a servo tick already running may
# still publish. Issue 13 asks for a stop within 1 s of the launcher's death (CI, loaded, saw the
# last moving command 0.72 s after a SIGHUP).
STOP_BUDGET_S = 1.0



@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGHUP], ids=["SIGKILL", "SIGHUP"])
def test_nodes_stop_when_the_launcher_dies(tmp_path, sig):
    from std_msgs.msg import Float64MultiArray

    from origami_arm_vs.nodes.common import RELIABLE_QOS

    params = tmp_path / "params_launcher_death.yaml"
    shutil.copy(ROOT / "config" / "params.yaml", params)
    logfile = tmp_path / "launch.log"
    log = open(logfile, "w")
    proc = start_launcher("sim", DOMAIN, log, "--params", str(params), "--skip", "reference_tool",
                          "--goal", "726,450,112")
    obs = Observer(DOMAIN, "launcher_death_probe")
    commands = []
    obs.node.create_subscription(Float64MultiArray, "tendons/command",
                                 lambda m: commands.append((time.monotonic(), np.array(m.data))), RELIABLE_QOS)
    try:
        obs.spin_for(90, lambda: any(np.any(c != 0) for _, c in commands), alive=proc, log=logfile)
        assert any(np.any(c != 0) for _, c in commands), "the arm never moved:\n" + logfile.read_text()[-3000:]
        nodes = alive_with(str(params))
        assert len(nodes) >= 5, f"expected the sim graph's nodes, found {nodes}"
        os.kill(proc.pid, sig)               # the launcher alone: its children run in their own sessions
        died = time.monotonic()
        proc.wait(10)
        obs.spin_for(3.0, lambda: not alive_with(str(params)))
        left = alive_with(str(params))
        gone_after = time.monotonic() - died
        assert not left, f"{len(left)} node(s) still running 3 s after the launcher got {sig!r}"
        obs.spin_for(0.5)                    # anything still in flight
        moving = [t for t, c in commands if np.any(c != 0)]
        last_moving_s = moving[-1] - died
        assert last_moving_s <= STOP_BUDGET_S, \
            f"the servo still commanded motion {last_moving_s:.3f} s after the launcher got {sig!r}"
        after = [c for t, c in commands if t > moving[-1]]
        # zeros only: the stop's zero command, and possibly the stale-data watchdog's if the
        # simulator went first
        assert after and all(np.all(c == 0) for c in after), \
            f"after the last moving command the servo sent {after} (expected zero commands only)"
        print(f"\n{sig!r}: {len(nodes)} nodes gone {gone_after:.2f} s after the launcher died; "
              f"last moving command {last_moving_s:+.3f} s after it, then {len(after)} zero command(s)")
    finally:
        obs.close()
        stop_group(proc)
        for pid in alive_with(str(params)):
            os.kill(pid, signal.SIGKILL)
        log.close()


# --------------------------------------------------------------------------- Ctrl-C (issue 13)
#: Issue 13: after one Ctrl-C the launcher and every node it started are gone within 8 s.
CTRL_C_BUDGET_S = 8.0


def _launched_by(launcher_pid: int) -> list[int]:
    """Live (not zombie) processes the launcher started, found by the lifeline variable it puts
    into every child's environment (runtime/lifeline.py), wherever they were reparented: the nodes
    and the helpers (the goal sender's command line names no params file)."""
    from origami_arm_vs.runtime.lifeline import SUPERVISOR_PID_ENV

    needle = f"{SUPERVISOR_PID_ENV}={launcher_pid}".encode() + b"\0"
    pids = []
    for d in pathlib.Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if needle in (d / "environ").read_bytes() + b"\0":
                    if (d / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                        pids.append(int(d.name))
            except OSError:
                continue
    return pids


def _ctrl_c_and_wait(proc, budget_s: float) -> tuple[float, list[int]]:
    """One SIGINT to the launcher's pid alone, as a terminal's Ctrl-C reaches it (its children run in
    sessions of their own). Returns how long until the launcher and everything it started were gone
    (bounded: at most ``budget_s`` + 1 s is waited), and what was left then."""
    os.kill(proc.pid, signal.SIGINT)
    sent = time.monotonic()
    left = []
    for _ in range(int((budget_s + 1.0) / 0.02) + 1):
        left = ([proc.pid] if proc.poll() is None else []) + _launched_by(proc.pid)
        if not left or time.monotonic() - sent > budget_s + 1.0:
            break
        time.sleep(0.02)
    return time.monotonic() - sent, left


def test_three_ctrl_c_cycles_in_a_row_stop_everything(tmp_path):
    """Three times: the sim launch with a goal until the arm moves (a nonzero tendons/command), then
    one Ctrl-C; the launcher and all its nodes gone within 8 s, exit code 130, no traceback."""
    from std_msgs.msg import Float64MultiArray

    from origami_arm_vs.nodes.common import RELIABLE_QOS

    obs = Observer(DOMAIN, "launcher_ctrl_c_probe")
    try:
        for cycle in range(3):
            params = tmp_path / f"params_ctrl_c_{cycle}.yaml"   # alive_with finds the nodes by it
            shutil.copy(ROOT / "config" / "params.yaml", params)
            logfile = tmp_path / f"launch_{cycle}.log"
            # A subscription of this cycle's own: the last one may still hold the previous cycle's commands.
            commands = []
            sub = obs.node.create_subscription(Float64MultiArray, "tendons/command",
                                               lambda m, box=commands: box.append(np.array(m.data)), RELIABLE_QOS)
            started = time.monotonic()
            with open(logfile, "w") as log:
                proc = start_launcher("sim", DOMAIN, log, "--params", str(params), "--skip", "reference_tool",
                                      "--goal", "726,450,112")
                try:
                    obs.spin_for(90, lambda: any(np.any(c != 0) for c in commands), alive=proc, log=logfile)
                    assert any(np.any(c != 0) for c in commands), \
                        f"cycle {cycle}: the arm never moved:\n" + logfile.read_text()[-3000:]
                    assert len(alive_with(str(params))) >= 5, f"cycle {cycle}: expected the sim graph's nodes"
                    moved_after = time.monotonic() - started
                    took, left = _ctrl_c_and_wait(proc, CTRL_C_BUDGET_S)
                finally:
                    stop_group(proc)
                    for pid in alive_with(str(params)) + _launched_by(proc.pid):
                        os.kill(pid, signal.SIGKILL)
                    obs.node.destroy_subscription(sub)
            out = logfile.read_text()
            assert not left and took <= CTRL_C_BUDGET_S, \
                f"cycle {cycle}: {left} still running {took:.2f} s after one Ctrl-C:\n{out[-3000:]}"
            assert proc.returncode == 130, f"cycle {cycle}: exit code {proc.returncode}:\n{out[-3000:]}"
            assert "Traceback" not in out, f"cycle {cycle}:\n{out[-5000:]}"
            print(f"\ncycle {cycle}: the arm moved {moved_after:.1f} s after the start; launcher and nodes gone "
                  f"{took:.2f} s after one Ctrl-C")
    finally:
        obs.close()


#: When the one Ctrl-C comes, in seconds after the launcher was started: in the interpreter's
#: start-up and the launcher's imports (~0.13 s here), while it starts the children, while they
#: import and construct, and once the graph runs.
CTRL_C_AT_S = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.5, 1.0, 2.0, 3.0)


def test_one_ctrl_c_at_any_point_of_the_start_ends_the_launch(tmp_path):
    """Exactly one SIGINT at each of CTRL_C_AT_S: the launcher always ends, with 130, within 8 s,
    and nothing it started is left. The one exception is a signal before launch.py's first line
    has run (the interpreter's own start-up, ~0.05 s here): no Python program can handle it, and
    Python ends with a KeyboardInterrupt traceback (death by SIGINT, or 1 if it came while the
    site module loaded); nothing can have been started then, and the traceback does not pass
    through launch.py."""
    for at in CTRL_C_AT_S:
        params = tmp_path / f"params_ctrl_c_at_{at}.yaml"
        shutil.copy(ROOT / "config" / "params.yaml", params)
        logfile = tmp_path / f"launch_at_{at}.log"
        with open(logfile, "w") as log:
            proc = start_launcher("sim", DOMAIN, log, "--params", str(params), "--skip", "reference_tool",
                                  "--goal", "726,450,112")
            try:
                time.sleep(at)
                took, left = _ctrl_c_and_wait(proc, CTRL_C_BUDGET_S)
            finally:
                stop_group(proc)
                for pid in alive_with(str(params)) + _launched_by(proc.pid):
                    os.kill(pid, signal.SIGKILL)
        out = logfile.read_text()
        assert not left and took <= CTRL_C_BUDGET_S, \
            f"Ctrl-C at {at} s: {left} still running {took:.2f} s later:\n{out[-3000:]}"
        before_first_line = ("KeyboardInterrupt" in out and "[launch]" not in out
                             and "origami_arm_vs/runtime/launch.py" not in out)
        assert proc.returncode == 130 or before_first_line, \
            f"Ctrl-C at {at} s: exit code {proc.returncode}:\n{out[-3000:]}"
        print(f"\nCtrl-C at {at} s: exit {proc.returncode}, everything gone after {took:.2f} s")
