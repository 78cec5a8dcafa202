"""tendon_driver as a real process against the emulator on a pty, observed by a separate rclpy
participant (private domain, LOCALHOST): missing port → ERROR and retries; emulator started →
connects, state flows, commands move the motors; the stop service holds while the controller
keeps publishing; a stale command stream stops the motors within 2 command periods; killing the
emulator → ERROR on /diagnostics within 1 s and no fresh state; a restart on the same path
reconnects by itself. No traceback; clean exit on SIGINT."""
import os
import pathlib
import subprocess
import sys
import time

import numpy as np
import pytest


from rosgraph import Observer, claim_domain, stop_group  # noqa: E402
from test_tendon_pty import Emulator  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOMAIN = claim_domain()
PERIOD = 0.1   # the controller's command period (10 Hz)


def start_driver(tmp, port, **overrides):
    import yaml

    params = yaml.safe_load((ROOT / "config" / "params.yaml").read_text())
    params.setdefault("tendon_driver", {"ros__parameters": {}})["ros__parameters"].update(serial_port=str(port),
                                                                                            telemetry_period_ms=5,
                                                                                            **overrides)
    path = tmp / "driver_params.yaml"
    path.write_text(yaml.safe_dump(params))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(DOMAIN),
               PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    log = open(tmp / "driver.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "origami_arm_vs.nodes.tendon_driver", "--ros-args",
                             "--params-file", str(path)], cwd=ROOT, env=env, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)
    return proc, log


def test_driver_lifecycle_over_a_pty(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    from origami_arm_vs.nodes.common import RELIABLE_QOS, stamp_to_s

    link = tmp_path / "tendon_board"
    proc, log = start_driver(tmp_path, link)
    obs = Observer(DOMAIN, "driver_probe")
    node = obs.node
    diags, states = [], []
    node.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda m: diags.append((time.monotonic(), m.status[0])), 10)
    node.create_subscription(JointState, "tendons/state", lambda m: states.append((time.monotonic(), m)), RELIABLE_QOS)
    cmd_pub = node.create_publisher(Float64MultiArray, "tendons/command", RELIABLE_QOS)
    stop_cli = node.create_client(Trigger, "tendon_driver/stop")
    resume_cli = node.create_client(Trigger, "tendon_driver/resume")
    sent = []
    ems = []

    def spin(seconds, until=lambda: False, command=None):
        """Spin (bounded); publish ``command`` every PERIOD when given, recording send times."""
        end = time.monotonic() + seconds
        next_cmd = time.monotonic()
        while time.monotonic() < end and not until():
            if command is not None and time.monotonic() >= next_cmd:
                cmd_pub.publish(Float64MultiArray(data=list(command)))
                sent.append(time.time())
                next_cmd += PERIOD
            obs.executor.spin_once(timeout_sec=0.01)
            assert proc.poll() is None, "driver died:\n" + (tmp_path / "driver.log").read_text()[-3000:]

    def level(d):
        return d[1].level[0]

    def call(cli):
        fut = cli.call_async(Trigger.Request())
        spin(5.0, fut.done)
        assert fut.done()
        return fut.result()

    try:
        # 1. No device yet: ERROR on /diagnostics, the node stays up and retries.
        spin(20.0, lambda: any(level(d) == 2 for d in diags))
        assert diags and level(diags[-1]) == 2 and "cannot open" in diags[-1][1].message
        assert not states
        # 2. The device appears: connected, state flows, commands move the motors.
        ems.append(Emulator(link))
        spin(10.0, lambda: bool(diags) and level(diags[-1]) == 0 and len(states) > 20)
        assert level(diags[-1]) == 0 and states, diags[-1][1].message
        assert list(states[-1][1].name) == ["m1_tendon1", "m1_tendons23", "m2_tendon1", "m2_tendons23"]
        assert np.allclose(states[-1][1].position, 80.0)
        spin(1.5, command=[5.0, 3.0, 0.0, 0.0])
        js = states[-1][1]
        assert js.velocity[0] == pytest.approx(5.0, abs=0.1) and js.position[0] > 84.0 and js.position[2] == 80.0
        # 3. Stop service while the controller keeps publishing: braked, and it stays braked.
        assert stop_cli.wait_for_service(timeout_sec=5.0)
        t_stop = time.monotonic()
        assert call(stop_cli).success
        spin(0.3, command=[5.0, 3.0, 0.0, 0.0])
        held = [m for t, m in states if t > t_stop + 0.1]
        spin(1.0, command=[5.0, 3.0, 0.0, 0.0])
        later = [m for t, m in states if t > t_stop + 0.4]
        assert held and later and all(v == 0.0 for m in later for v in m.velocity)
        assert later[-1].position[0] == pytest.approx(held[0].position[0], abs=0.02)
        assert "stop" in diags[-1][1].message and level(diags[-1]) == 1
        assert call(resume_cli).success
        spin(1.0, command=[5.0, 3.0, 0.0, 0.0])
        assert states[-1][1].velocity[0] > 4.0
        # 4. The controller goes silent: motors stopped within 2 command periods of its last command.
        t_last = sent[-1]
        spin(1.0)
        zero = [m for t, m in states if stamp_to_s(m.header.stamp) > t_last and all(v == 0.0 for v in m.velocity)]
        assert zero
        t_zero = stamp_to_s(zero[0].header.stamp) - t_last
        moving_before = [m for m in (s for _, s in states) if stamp_to_s(m.header.stamp) > t_last - 0.05
                         and stamp_to_s(m.header.stamp) < t_last + 0.1 and m.velocity[0] > 4.0]
        assert moving_before and t_zero <= 2 * PERIOD, t_zero
        # ... and /diagnostics says so (WARN until the next command).
        assert level(diags[-1]) == 1 and "controller silent" in diags[-1][1].message, diags[-1][1].message
        # 5. Kill the emulator: ERROR within 1 s, and no fresh state after that.
        spin(0.5, command=[2.0, 2.0, 2.0, 2.0])
        t_kill = time.monotonic()
        ems[-1].kill()
        spin(1.5, lambda: any(level(d) == 2 and d[0] > t_kill for d in diags))
        err = [t for t, d in diags if t > t_kill and d.level[0] == 2]
        assert err and err[0] - t_kill < 1.0, diags[-1][1].message
        t_err = err[0] - t_kill
        spin(1.0)
        assert not [t for t, _ in states if t > t_kill + 0.1]
        # 6. Restart on the same path: reconnects by itself.
        t_restart = time.monotonic()
        ems.append(Emulator(link))
        spin(10.0, lambda: [t for t, _ in states if t > t_restart])
        fresh = [t for t, _ in states if t > t_restart]
        assert fresh, (tmp_path / "driver.log").read_text()[-2000:]
        spin(1.0)
        # Connected again, and still nobody commanding since the kill: WARN until a command comes.
        assert level(diags[-1]) == 1 and "controller silent" in diags[-1][1].message, diags[-1][1].message
        spin(1.0, command=[0.0, 0.0, 0.0, 0.0])
        assert level(diags[-1]) == 0, diags[-1][1].message
        values = {kv.key: kv.value for kv in diags[-1][1].values}
        print(f"\nERROR on /diagnostics {1000 * t_err:.0f} ms after the kill; "
              f"fresh state {1000 * (fresh[0] - t_restart):.0f} ms "
              "after the restart (emulator start-up included); "
              f"motors stopped {1000 * t_zero:.0f} ms after the last command; "
              f"diagnostics: {values}")
        assert values["reconnects"] == "1" and values["crc_errors"] == "0"
        for key in ("connection", "last_telemetry_age_s", "faults", "crc_errors"):
            assert key in values
    finally:
        obs.close()
        stop_group(proc)
        log.close()
        for em in ems:
            em.stop()
    assert proc.returncode == 0
    text = (tmp_path / "driver.log").read_text()
    assert "Traceback" not in text
    assert text.count("cannot open") == 2           # one clear line per outage (start, kill), not one per retry
    assert "link lost" in text and "connected to tendon board" in text


def test_a_three_module_driver_runs_six_channels_named_per_module(tmp_path):
    """n_modules 3 (the one shared parameter) makes the driver a 6-channel one: it connects to a
    6-channel board, names the joints per module and moves every channel as commanded."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from origami_arm_vs.nodes.common import RELIABLE_QOS

    link = tmp_path / "tendon_board"
    em = Emulator(link, "--channels", "6", "--initial-mm", *["40"] * 6)
    proc, log = start_driver(tmp_path, link, n_modules=3)
    obs = Observer(DOMAIN, "driver6_probe")
    states = []
    obs.node.create_subscription(JointState, "tendons/state", states.append, RELIABLE_QOS)
    pub = obs.node.create_publisher(Float64MultiArray, "tendons/command", RELIABLE_QOS)
    command = [1.5, -1.5, 1.5, -1.5, 1.5, -1.5]
    try:
        assert obs.spin_until(lambda: len(states) >= 5 or proc.poll() is not None, 20.0), \
            (tmp_path / "driver.log").read_text()[-3000:]
        assert list(states[-1].name) == [f"m{i}_{c}" for i in (1, 2, 3) for c in ("tendon1", "tendons23")]
        start = np.array(states[-1].position)
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            pub.publish(Float64MultiArray(data=command))
            obs.spin_for(PERIOD)
        moved = np.array(states[-1].position) - start
        assert np.all(np.sign(moved) == np.sign(command)) and np.all(np.abs(moved) > 0.5), moved
    finally:
        obs.close()
        stop_group(proc)
        log.close()
        em.stop()


def test_a_two_module_channel_list_on_a_three_module_arm_is_refused_in_one_line(tmp_path):
    proc, log = start_driver(tmp_path, tmp_path / "nothing", n_modules=3, tendon_min_mm=[80.0, 80.0, 80.0, 80.0])
    try:
        rc = proc.wait(timeout=30)
    finally:
        stop_group(proc)
        log.close()
    text = (tmp_path / "driver.log").read_text()
    assert rc == 2 and "Traceback" not in text, text[-3000:]
    assert "6 tendon channels" in text and "tendon_min_mm" in text, text[-3000:]
