"""The process supervisor with real child processes."""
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

from origami_arm_vs.runtime.supervisor import NodeSpec, Supervisor

pytestmark = pytest.mark.slow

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


def test_a_stop_last_child_outlives_the_others_stop(tmp_path, supervisors):
    """The board emulator is stopped after the driver: the host's last zero command reaches it."""
    stamp = script("""
        import signal, sys, time
        def bye(*_):
            time.sleep(0.3)   # a node's teardown: it still talks to the board
            print('bye at', time.monotonic(), flush=True); sys.exit(0)
        signal.signal(signal.SIGINT, bye)
        print('ready', flush=True)
        time.sleep(30)
    """)
    sup, log = make([NodeSpec("board", stamp, stop_last=True), NodeSpec("driver", stamp)], stop_timeout_s=5.0)
    supervisors.append(sup)
    sup.start()
    assert wait_for(lambda: "[board] ready" in log.text() and "[driver] ready" in log.text())
    assert sup.stop() == {"board": 0, "driver": 0}
    at = {name: float(line.rsplit(" ", 1)[1]) for line in log.text().splitlines()
          for name in ("board", "driver") if line.startswith(f"[{name}] bye at")}
    assert at["driver"] < at["board"], at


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


def test_a_ctrl_c_while_starting_leaves_no_child_untracked(tmp_path):
    """One SIGINT to a launcher at a random moment of start() (30 children): every child it started
    is stopped. The handler used to raise KeyboardInterrupt wherever the main thread was; inside
    subprocess.Popen, after the fork, that child was never tracked and so never stopped (16 of 30
    tries left one). Each child's command line carries a marker, so an untracked one is found in /proc."""
    import random

    rng = random.Random(0)
    for attempt in range(8):   # the old handler left a child in about 1 try of 2
        marker = f"untracked-probe-{os.getpid()}-{attempt}"
        launcher = textwrap.dedent(f"""
            import sys
            from origami_arm_vs.runtime.supervisor import NodeSpec, Supervisor
            child = ('/bin/sh', '-c', 'sleep 20; :', {marker!r})
            sup = Supervisor([NodeSpec(f'n{{i}}', child) for i in range(30)], stop_timeout_s=2.0, kill_timeout_s=1.0)
            print('READY', flush=True)
            sys.exit(sup.run(timeout_s=20))
        """)
        proc = subprocess.Popen([PY, "-c", launcher], stdout=subprocess.PIPE, text=True, cwd=ROOT,
                                env={**os.environ, "PYTHONPATH": str(ROOT)})
        try:
            assert proc.stdout.readline().strip() == "READY"
            time.sleep(rng.uniform(0.0, 0.03))        # start() of 30 children takes longer than this
            proc.send_signal(signal.SIGINT)
            rc = proc.wait(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=5)
        left = [int(d.name) for d in pathlib.Path("/proc").iterdir()
                if d.name.isdigit() and alive(int(d.name)) and _cmdline_has(d, marker)]
        for pid in left:
            os.kill(pid, signal.SIGKILL)
        assert rc == 130 and not left, f"attempt {attempt}: exit {rc}, {len(left)} child(ren) left running"


def _cmdline_has(proc_dir, text):
    try:
        return text.encode() in (proc_dir / "cmdline").read_bytes()
    except OSError:
        return False
