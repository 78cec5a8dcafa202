"""The launcher dies — killed outright or its terminal closed — and takes the node graph with it:
every node is gone within 3 s, the servo stops commanding motion within 1 s and its last word is
zero (runtime/lifeline.py, nodes/common.spin). Real launcher, real node processes, real Fast DDS on loopback."""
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
