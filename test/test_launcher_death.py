"""The launcher dies — killed outright or its terminal closed — and takes the node graph with it:
every node is gone within 3 s, and the servo's last word is one zero command (runtime/lifeline.py,
nodes/common.spin). Real launcher, real node processes, real Fast DDS on loopback."""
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
GRACE_S = 0.1    # commands published before the death may still be on their way this long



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
        late = [c for t, c in commands if t > died + GRACE_S]
        assert not any(np.any(c != 0) for c in late), f"a moving command after the launcher died: {late}"
        assert len(late) <= 1, f"{len(late)} commands after the launcher died (at most one zero)"
        assert np.all(commands[-1][1] == 0), "the servo's last command was not zero"
        print(f"\n{sig!r}: {len(nodes)} nodes gone {gone_after:.2f} s after the launcher died; "
              f"{len(late)} command(s) after the death, all zero")
    finally:
        obs.close()
        stop_group(proc)
        for pid in alive_with(str(params)):
            os.kill(pid, signal.SIGKILL)
        log.close()
