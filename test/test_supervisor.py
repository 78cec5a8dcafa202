"""The process supervisor with real child processes, and the launcher's ROS-free argument handling."""
import ast
import io
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from origami_arm_vs.runtime import launch
from origami_arm_vs.runtime.supervisor import NodeSpec, Supervisor

PY = sys.executable
ROOT = pathlib.Path(__file__).resolve().parents[1]


class Log(io.TextIOBase):
    """A thread-safe text sink the test can read while reader threads write."""

    def __init__(self):
        self._buf = []
        self._lock = threading.Lock()

    def write(self, s):
        with self._lock:
            self._buf.append(s)
        return len(s)

    def text(self):
        with self._lock:
            return "".join(self._buf)


def script(body):
    return (PY, "-c", textwrap.dedent(body))


def wait_for(pred, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def alive(pid):
    """True if ``pid`` is a live (non-zombie) process, from /proc."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read()
    except OSError:
        return False
    return stat[stat.rfind(b")") + 2:].split()[0] != b"Z"


SLEEPER = script("""
    import time
    print('ready', flush=True)
    time.sleep(30)
""")


def make(specs, **kw):
    log = Log()
    kw.setdefault("stop_timeout_s", 2.0)
    kw.setdefault("kill_timeout_s", 1.0)
    return Supervisor(specs, log=log, **kw), log


@pytest.fixture
def supervisors():
    """Every supervisor a test makes is stopped, and its processes checked gone."""
    made = []
    yield made
    for sup in made:
        sup.stop()
        assert not [p for _, p in sup.history if alive(p)]


def test_output_lines_are_prefixed_with_the_node_name(supervisors):
    sup, log = make([
        NodeSpec("talker", script("""
            import sys
            print('hello one'); print('hello two')
            print('on stderr', file=sys.stderr)
        """), oneshot=True),
        NodeSpec("other", script("print('x' * 3)"), oneshot=True),
    ])
    supervisors.append(sup)
    assert sup.run(timeout_s=10) == 0
    lines = log.text().splitlines()
    for expected in ("[talker] hello one", "[talker] hello two", "[talker] on stderr",
                     "[other] xxx"):
        assert expected in lines
    assert lines.index("[talker] hello one") < lines.index("[talker] hello two")


def test_log_dir_gets_one_file_per_node(tmp_path, supervisors):
    sup, _ = make([NodeSpec("a", script("print('to file')"), oneshot=True)],
                  log_dir=str(tmp_path / "logs"))
    supervisors.append(sup)
    assert sup.run(timeout_s=10) == 0
    assert "[a] to file" in (tmp_path / "logs" / "a.log").read_text()


def test_stop_sends_sigint_and_a_clean_exit_is_reported(supervisors):
    sup, log = make([NodeSpec("polite", script("""
        import signal, sys, time
        def bye(*_):
            print('got SIGINT', flush=True); sys.exit(0)
        signal.signal(signal.SIGINT, bye)
        print('ready', flush=True)
        time.sleep(30)
    """))], stop_timeout_s=5.0)
    supervisors.append(sup)
    sup.start()
    assert wait_for(lambda: "[polite] ready" in log.text())
    t0 = time.monotonic()
    codes = sup.stop()
    assert time.monotonic() - t0 < 2.0
    assert codes == {"polite": 0}
    assert "[polite] got SIGINT" in log.text()
    assert sup.stop() == codes  # idempotent


def test_a_child_ignoring_sigint_is_escalated_within_the_timeouts(supervisors):
    sup, log = make([
        NodeSpec("deaf_int", script("""
            import signal, time
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            print('ready', flush=True); time.sleep(30)
        """)),
        NodeSpec("deaf_both", script("""
            import signal, time
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            print('ready', flush=True); time.sleep(30)
        """)),
    ], stop_timeout_s=0.5, kill_timeout_s=0.5)
    supervisors.append(sup)
    sup.start()
    assert wait_for(lambda: log.text().count("] ready") == 2)
    t0 = time.monotonic()
    codes = sup.stop()
    elapsed = time.monotonic() - t0
    assert codes == {"deaf_int": -signal.SIGTERM, "deaf_both": -signal.SIGKILL}
    assert 1.0 <= elapsed < 2.5, elapsed  # 0.5 s SIGINT wait + 0.5 s SIGTERM wait, then SIGKILL
    assert "sending SIGTERM" in log.text() and "sending SIGKILL" in log.text()


def test_grandchildren_in_the_process_group_go_too(supervisors):
    sup, log = make([NodeSpec("forker", script(f"""
        import subprocess, time
        p = subprocess.Popen([{PY!r}, '-c', 'import time; time.sleep(30)'])
        print('grandchild', p.pid, flush=True)
        time.sleep(30)
    """))])
    supervisors.append(sup)
    sup.start()
    assert wait_for(lambda: "[forker] grandchild" in log.text())
    gpid = int(log.text().split("[forker] grandchild ")[1].split()[0])
    assert alive(gpid)
    sup.stop()
    assert wait_for(lambda: not alive(gpid), 2.0)


def test_a_dead_leaders_leftover_group_is_killed(supervisors):
    sup, log = make([NodeSpec("leaver", script(f"""
        import subprocess
        p = subprocess.Popen([{PY!r}, '-c', 'import time; time.sleep(30)'])
        print('grandchild', p.pid, flush=True)
    """), required=False), NodeSpec("keep", SLEEPER)])
    supervisors.append(sup)
    sup.start()
    assert wait_for(lambda: "[leaver] grandchild" in log.text())
    gpid = int(log.text().split("[leaver] grandchild ")[1].split()[0])
    assert wait_for(lambda: sup.poll() or sup.state("leaver") == "dead")
    assert wait_for(lambda: not alive(gpid), 2.0)


def test_a_required_child_dying_ends_run_and_is_named(supervisors):
    sup, log = make([
        NodeSpec("crasher", script("import time, sys; time.sleep(0.2); sys.exit(3)")),
        NodeSpec("bystander", SLEEPER),
    ])
    supervisors.append(sup)
    t0 = time.monotonic()
    rc = sup.run(timeout_s=10)
    assert rc != 0
    assert time.monotonic() - t0 < 5
    assert "[launch] node crasher died with exit code 3" in log.text()
    pids = dict(sup.history)
    assert not alive(pids["bystander"])


def test_a_non_required_child_dying_does_not_end_run(supervisors):
    sup, log = make([
        NodeSpec("flaky", script("import sys; sys.exit(4)"), required=False),
        NodeSpec("steady", SLEEPER),
    ])
    supervisors.append(sup)
    rc = sup.run(until=lambda: 5 if sup.state("flaky") == "dead" else None, timeout_s=10)
    assert rc == 5
    assert "node flaky exited with code 4 (not required; continuing)" in log.text()


def test_respawn_restarts_a_crashing_node(tmp_path, supervisors):
    counter = tmp_path / "runs"
    sup, log = make([NodeSpec("phoenix", script(f"""
        import pathlib, sys, time
        p = pathlib.Path({str(counter)!r})
        n = int(p.read_text()) + 1 if p.exists() else 1
        p.write_text(str(n))
        if n < 3:
            sys.exit(1)
        print('alive on run', n, flush=True)
        time.sleep(30)
    """), respawn=True, respawn_delay_s=0.05)])
    supervisors.append(sup)
    rc = sup.run(until=lambda: 0 if "alive on run 3" in log.text() else None, timeout_s=10)
    assert rc == 0
    assert sup.respawns("phoenix") == 2
    assert len(sup.history) == 3
    assert log.text().count("respawning in 0.05 s") == 2


def test_respawn_is_bounded(supervisors):
    sup, log = make([NodeSpec("doomed", script("import sys; sys.exit(1)"), respawn=True,
                              respawn_delay_s=0.0, max_respawns=3)])
    supervisors.append(sup)
    t0 = time.monotonic()
    rc = sup.run(timeout_s=10)
    assert rc != 0 and time.monotonic() - t0 < 5
    assert len(sup.history) == 4  # the first run and three respawns
    assert "node doomed died with exit code 1 (respawn limit 3 reached)" in log.text()


def test_until_ends_run_with_its_code(supervisors):
    sup, _ = make([NodeSpec("a", SLEEPER), NodeSpec("b", SLEEPER)])
    supervisors.append(sup)
    t0 = time.monotonic()
    rc = sup.run(until=lambda: 7 if time.monotonic() - t0 > 0.3 else None, timeout_s=10)
    assert rc == 7
    assert time.monotonic() - t0 < 3
    assert sup.pids() == {}


def test_run_times_out_non_zero(supervisors):
    sup, log = make([NodeSpec("a", SLEEPER)])
    supervisors.append(sup)
    t0 = time.monotonic()
    assert sup.run(timeout_s=0.4) == 124
    assert 0.4 <= time.monotonic() - t0 < 3
    assert "timeout" in log.text()


def test_a_command_that_cannot_start_leaves_nothing_running():
    sup, _ = make([NodeSpec("ok", SLEEPER), NodeSpec("bad", ("/nonexistent/binary",))])
    with pytest.raises(FileNotFoundError):
        sup.start()
    assert sup.history and not [p for _, p in sup.history if alive(p)]


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_to_the_launcher_stops_the_children(sig, code):
    launcher = textwrap.dedent(f"""
        import sys
        from origami_arm_vs.runtime.supervisor import NodeSpec, Supervisor
        sleeper = ({PY!r}, '-c', 'import time; time.sleep(30)')
        sup = Supervisor([NodeSpec('a', sleeper), NodeSpec('b', sleeper)],
                         stop_timeout_s=2.0, kill_timeout_s=1.0)
        said = []
        def until():
            if not said and len(sup.pids()) == 2:
                said.append(1)
                print('PIDS', *sup.pids().values(), flush=True)
        sys.exit(sup.run(until=until, timeout_s=20))
    """)
    proc = subprocess.Popen([PY, "-c", launcher], stdout=subprocess.PIPE, text=True, cwd=ROOT,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        line = ""
        for _ in range(50):  # bounded: the launcher prints its own notes first, if any
            line = proc.stdout.readline()
            if line.startswith("PIDS") or not line:
                break
        pids = [int(p) for p in line.split()[1:]]
        assert len(pids) == 2 and all(alive(p) for p in pids)
        proc.send_signal(sig)
        rc = proc.wait(timeout=8)
        out = proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
    assert rc == code
    assert "stopping all nodes" in out
    assert wait_for(lambda: not any(alive(p) for p in pids), 2.0)


# --------------------------------------------------------------------------- launcher
def test_launch_module_has_no_top_level_ros_import():
    tree = ast.parse((ROOT / "origami_arm_vs" / "runtime" / "launch.py").read_text())
    top = []
    for node in tree.body:  # module-level statements only; imports inside functions are fine
        if isinstance(node, ast.Import):
            top += [a.name.split(".")[0] for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            top.append(node.module.split(".")[0])
    assert not set(top) & {"rclpy", "std_msgs", "geometry_msgs", "launch", "launch_ros"}


def test_unknown_node_name_is_a_clear_usage_error(capsys):
    assert launch.main(["--only", "arc_fitter,bogus"]) == 2
    err = capsys.readouterr().err
    assert "bogus" in err and "servo_controller" in err and "Traceback" not in err
    assert launch.main(["--skip", "nope"]) == 2
    assert "nope" in capsys.readouterr().err


def test_unknown_node_name_from_the_command_line():
    res = subprocess.run([PY, "-m", "origami_arm_vs.runtime.launch", "--only", "bogus"], cwd=ROOT,
                         capture_output=True, text=True, timeout=20)
    assert res.returncode == 2
    assert "unknown node name(s) bogus" in res.stderr and "Traceback" not in res.stderr


def test_missing_node_module_is_reported_without_a_traceback(monkeypatch, capsys):
    monkeypatch.setattr(launch, "NODE_PACKAGE", "origami_arm_vs._no_such_nodes")
    assert launch.main(["--profile", "sim"]) == 2
    err = capsys.readouterr().err
    assert "not available yet" in err and "arm_simulator" in err and "Traceback" not in err


def test_bad_goal_is_a_usage_error(capsys):
    assert launch.main(["--goal", "1,2"]) == 2
    assert "u,v,yaw_deg" in capsys.readouterr().err
    assert launch.main(["--help"]) == 0


def test_env_sets_localhost_for_sim_and_hil_unless_the_user_did():
    for profile in ("sim", "hil"):
        env, notes = launch.build_env(profile, {"PATH": "/bin"})
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert any("LOCALHOST" in n for n in notes)
    env, notes = launch.build_env("sim", {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert any("kept" in n for n in notes)
    env, _ = launch.build_env("rig", {})
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE" not in env


def test_env_points_fast_dds_at_the_package_profile():
    import xml.etree.ElementTree as ET

    env, notes = launch.build_env("sim", {})
    path = env[launch.FASTDDS_KEY]
    assert path.endswith("config/fastdds_localhost.xml") and any(path in n for n in notes)
    root = ET.parse(path).getroot()
    text = ET.tostring(root, encoding="unicode")
    # Images need a shared-memory segment larger than one 1280x720 bgr8 frame; UDP on loopback only.
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    assert int(root.find(".//f:segment_size", ns).text) >= 4 * 1280 * 720 * 3
    assert [a.text for a in root.iterfind(".//f:interfaceWhiteList/f:address", ns)] == ["127.0.0.1"], text
    env, _ = launch.build_env("rig", {})
    assert env[launch.FASTDDS_KEY].endswith("config/fastdds.xml")
    assert "interfaceWhiteList" not in open(env[launch.FASTDDS_KEY]).read()
    env, notes = launch.build_env("sim", {launch.FASTDDS_KEY: "/my/profile.xml"})
    assert env[launch.FASTDDS_KEY] == "/my/profile.xml" and any("kept" in n for n in notes)
    env, notes = launch.build_env("sim", {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    assert launch.FASTDDS_KEY not in env


def test_env_domain_id():
    env, notes = launch.build_env("sim", {"ROS_DOMAIN_ID": "3"}, domain_id=42)
    assert env["ROS_DOMAIN_ID"] == "42" and "ROS_DOMAIN_ID=42" in notes
    env, _ = launch.build_env("sim", {"ROS_DOMAIN_ID": "3"})
    assert env["ROS_DOMAIN_ID"] == "3"
    with pytest.raises(launch.LaunchError):
        launch.build_env("sim", {}, domain_id=500)


def test_select_nodes():
    assert launch.select_nodes("sim") == launch.PROFILES["sim"]
    assert launch.select_nodes("rig", skip="tendon_driver,camera_capture") == [
        "marker_tracker", "arc_fitter", "reference_generator", "servo_controller", "reference_tool"]
    assert launch.select_nodes("sim", only="reference_tool") == ["reference_tool"]
    with pytest.raises(launch.LaunchError, match="no nodes left"):
        launch.select_nodes("sim", only="arc_fitter", skip="arc_fitter")
    for nodes in launch.PROFILES.values():
        assert set(nodes) <= set(launch.ALL_NODES)


def test_specs_run_each_node_with_the_params_file(tmp_path):
    params = tmp_path / "p.yaml"
    specs = launch.build_specs(["arc_fitter"], params, goal=(-10.0, 5.0, 90.0), watch=True)
    assert specs[0].argv == (sys.executable, "-m", "origami_arm_vs.nodes.arc_fitter",
                             "--ros-args", "--params-file", str(params))
    assert specs[1].argv[-1] == "--send-goal=-10.0,5.0,90.0" and specs[1].oneshot
    assert specs[2].argv[-1] == "--watch" and specs[2].oneshot


def test_goal_parsing_and_yaw_quaternion():
    assert launch.parse_goal("320, 240.5, -30") == (320.0, 240.5, -30.0)
    for bad in ("1,2", "a,b,c", "1,2,nan"):
        with pytest.raises(ValueError):
            launch.parse_goal(bad)
    x, y, z, w = launch.yaw_quaternion(90.0)
    assert (x, y) == (0.0, 0.0) and z == pytest.approx(2 ** -0.5) and w == pytest.approx(2 ** -0.5)
    assert launch.yaw_quaternion(0.0) == (0.0, 0.0, 0.0, 1.0)


def test_hold_detector_needs_a_sustained_hold():
    d = launch.HoldDetector(2.0)
    d.update(0.0, True)
    assert not d.converged(1.9)
    d.update(1.0, False)
    d.update(1.5, True)
    assert not d.converged(3.4) and d.converged(3.5)


def test_respawn_option_marks_only_the_named_nodes(tmp_path):
    from origami_arm_vs.runtime.launch import build_specs

    specs = build_specs(["arc_fitter", "servo_controller"], tmp_path / "p.yaml", respawn=["arc_fitter"])
    assert {s.name: s.respawn for s in specs} == {"arc_fitter": True, "servo_controller": False}


def test_respawn_of_a_node_not_started_is_a_usage_error(capsys):
    from origami_arm_vs.runtime.launch import main

    assert main(["--only", "arc_fitter", "--respawn", "servo_controller"]) == 2
    assert "servo_controller" in capsys.readouterr().err
