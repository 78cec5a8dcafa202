"""runtime/lifeline: a child started by the launcher stops when the launcher dies, however it dies;
a child started any other way is untouched. Real processes, real signals."""
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from origami_arm_vs.runtime import lifeline

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable

# A "launcher" that starts one lifeline child, prints the child's pid and then sleeps; the child
# reports "lost" through on_lost (or dies of the kernel's SIGTERM, whichever comes first).
PARENT = textwrap.dedent("""
    import subprocess, sys, time
    from origami_arm_vs.runtime import lifeline
    child = subprocess.Popen([sys.executable, "-c", sys.argv[1]], env=lifeline.child_env(__import__("os").environ),
                             start_new_session=True)
    print(child.pid, flush=True)
    time.sleep(60)
""")
CHILD = textwrap.dedent("""
    import os, signal, sys, time
    from origami_arm_vs.runtime import lifeline
    signal.signal(signal.SIGTERM, signal.SIG_IGN if "{mode}" == "fallback" else signal.SIG_DFL)
    def lost():
        os._exit(7)
    assert lifeline.watch_parent(lost)
    time.sleep(60)
""")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie that nobody reaps (its parent is gone, init reaps soon) counts as gone.
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.parametrize("mode", ["pdeathsig", "fallback"])
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGHUP])
def test_child_stops_within_a_second_of_its_launchers_death(mode, sig):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    parent = subprocess.Popen([PY, "-c", PARENT, CHILD.format(mode=mode)], stdout=subprocess.PIPE, text=True,
                              env=env, start_new_session=True)
    try:
        child = int(parent.stdout.readline())
        time.sleep(0.5)                       # the child is up and watching
        assert _alive(child)
        os.kill(parent.pid, sig)
        parent.wait(5)
        t0 = time.monotonic()
        while _alive(child) and time.monotonic() - t0 < 3.0:
            time.sleep(0.02)
        gone_after = time.monotonic() - t0
        assert not _alive(child), f"child {child} still alive 3 s after its launcher died ({mode})"
        assert gone_after < 1.0, f"child took {gone_after:.2f} s to stop ({mode})"
    finally:
        for pid in (parent.pid,):
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_a_child_not_started_by_the_launcher_is_untouched():
    calls = []
    assert lifeline.watch_parent(lambda: calls.append(1), env={}) is False
    assert lifeline.watch_parent(lambda: calls.append(1), env={lifeline.SUPERVISOR_PID_ENV: "x"}) is False
    time.sleep(0.3)
    assert calls == []


def test_a_launcher_gone_before_the_watch_starts_is_noticed_at_once():
    calls = []
    # A pid that is not this process's parent: as if the launcher died before the child looked.
    assert lifeline.watch_parent(lambda: calls.append(time.monotonic()), env={lifeline.SUPERVISOR_PID_ENV: "2"},
                                 poll_s=0.01) is True
    t0 = time.monotonic()
    while not calls and time.monotonic() - t0 < 2.0:
        time.sleep(0.01)
    assert calls and calls[0] - t0 < 0.5


def test_child_env_names_the_supervisor():
    env = lifeline.child_env({"A": "1"})
    assert env == {"A": "1", lifeline.SUPERVISOR_PID_ENV: str(os.getpid())}
