"""A child's lifeline to the launcher that started it: when the launcher dies, the child stops.

The launcher runs every node in its own session (so one Ctrl-C in a terminal reaches the
launcher alone, which then stops the children in order). Nothing else ties a child's life to
the launcher: killed outright (SIGKILL, the OOM killer, a closed terminal), it left every node
running — on a rig, a servo commanding tendons with no supervisor.

The supervisor puts its pid into each child's environment (:data:`SUPERVISOR_PID_ENV`). A child
that finds it there asks the kernel for SIGTERM when its parent dies (Linux ``PR_SET_PDEATHSIG``;
the child treats SIGTERM as a shutdown request) and also watches its parent pid from a daemon
thread, the portable fallback and the guard against a parent that died before the request was
made. A child started any other way (``ros2 run``, ``ros2 launch``) has no such variable and
behaves exactly as before.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from typing import Callable, Mapping

#: Environment variable carrying the supervising launcher's pid to its children.
SUPERVISOR_PID_ENV = "ORIGAMI_ARM_VS_SUPERVISOR_PID"
#: How often the fallback thread looks at the parent pid (s); the launcher's death is noticed
#: within this long even where the kernel sends no signal.
POLL_S = 0.2
_PR_SET_PDEATHSIG = 1   # <linux/prctl.h>


def child_env(env: Mapping[str, str], supervisor_pid: int | None = None) -> dict:
    """``env`` plus the lifeline variable naming ``supervisor_pid`` (default: this process)."""
    out = dict(env)
    out[SUPERVISOR_PID_ENV] = str(os.getpid() if supervisor_pid is None else supervisor_pid)
    return out


def _request_parent_death_signal(sig: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def watch_parent(on_lost: Callable[[], None], env: Mapping[str, str] = os.environ,
                 poll_s: float = POLL_S) -> bool:
    """Arrange for ``on_lost()`` (once, from a daemon thread) when the supervising launcher dies.

    Returns False, doing nothing, when this process was not started by the launcher. Otherwise
    the kernel also sends SIGTERM on the parent's death (Linux), so a process blocked in C code
    still hears of it. ``on_lost`` must be safe to call from another thread.
    """
    text = env.get(SUPERVISOR_PID_ENV, "")
    try:
        parent = int(text)
    except ValueError:
        return False
    if parent <= 1:
        return False
    _request_parent_death_signal(signal.SIGTERM)

    def watch():
        while os.getppid() == parent:
            time.sleep(poll_s)
        on_lost()

    threading.Thread(target=watch, name="lifeline", daemon=True).start()
    return True
