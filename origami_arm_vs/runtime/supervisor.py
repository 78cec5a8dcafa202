"""A small process supervisor: one OS process per node, the way ``ros2 launch`` runs them.

The pip ROS wheels have no ``launch``/``launch_ros`` (doc/design.md §6), so :mod:`origami_arm_vs.runtime.launch`
starts the node set with this. Pure standard library; no ROS here.

What it does, and the bounds it keeps:

- Every child runs in its own session / process group (``start_new_session=True``), so a Ctrl-C at
  the terminal reaches only the supervisor, which then tears the children down in order. Signals
  go to the child's whole process group, so anything a node forks goes with it.
- stdout and stderr of a child share one pipe; a reader thread per child writes every line as
  ``[name] line`` to ``log`` (one lock for all writers, so lines never interleave mid-line), and
  to ``<log_dir>/<name>.log`` when a log directory is given
  (:class:`~origami_arm_vs.runtime.line_log.LineLog`).
- :meth:`Supervisor.poll` reports exits and respawns nodes that ask for it, at most
  ``max_respawns`` times each (then the node counts as dead). When a child's main process exits,
  whatever is left in its process group is killed (SIGKILL): those would be orphans.
- :meth:`Supervisor.stop` sends SIGINT to every group, waits ``stop_timeout_s``, then SIGTERM,
  waits ``kill_timeout_s``, then SIGKILL and waits ``kill_timeout_s`` once more. A second Ctrl-C
  (or SIGTERM) during that wait skips to the next step. Every wait is bounded; stop is idempotent.
- :meth:`Supervisor.run` is the launcher's main loop; its ``finally`` always calls :meth:`stop`.

Limits: a grandchild that leaves its process group on purpose (its own ``setsid``) escapes the
group signals; the nodes of this package do not do that. Linux (``/proc``) is assumed for telling
live group members from zombies; elsewhere a group with a zombie in it counts as alive.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Optional, Sequence, TextIO

from origami_arm_vs.runtime.lifeline import child_env
from origami_arm_vs.runtime.line_log import LineLog

#: Exit codes of :meth:`Supervisor.run`.
EXIT_OK = 0
EXIT_NODE_DIED = 1
EXIT_TIMEOUT = 124
EXIT_SIGINT = 128 + signal.SIGINT    # 130
EXIT_SIGTERM = 128 + signal.SIGTERM  # 143

POLL_PERIOD_S = 0.1
_WAIT_STEP_S = 0.02
_READER_JOIN_S = 2.0


@dataclass(frozen=True)
class NodeSpec:
    """One child process."""

    name: str
    argv: tuple[str, ...]            #: the command, e.g. (sys.executable, '-m', 'pkg.mod', ...)
    respawn: bool = False            #: start it again when it exits (while not stopping)
    respawn_delay_s: float = 1.0
    required: bool = True            #: its death (without respawn) ends :meth:`Supervisor.run`
    env: dict = field(default_factory=dict)  #: extra environment on top of the supervisor's
    max_respawns: int = 5            #: respawn budget; after that the node counts as dead
    #: A task meant to finish (a goal sender, a watcher): exit code 0 is success, not death.
    oneshot: bool = False
    #: Stopped only once every other child has gone (the board emulator: a host stops before its
    #: board is switched off, so the driver's last zero command still reaches it).
    stop_last: bool = False

    def __post_init__(self):
        if not self.name or any(c.isspace() for c in self.name):
            raise ValueError(f"node name must be non-empty without spaces, got {self.name!r}")
        if not self.argv:
            raise ValueError(f"node {self.name}: empty argv")
        object.__setattr__(self, "argv", tuple(str(a) for a in self.argv))
        if not self.respawn_delay_s >= 0:
            raise ValueError(f"node {self.name}: respawn_delay_s must be >= 0")
        if int(self.max_respawns) < 0:
            raise ValueError(f"node {self.name}: max_respawns must be >= 0")


# Child states.
_IDLE, _RUNNING, _RESPAWN_WAIT, _DONE, _DEAD = "idle", "running", "respawn-wait", "done", "dead"


class _Child:
    def __init__(self, spec: NodeSpec):
        self.spec = spec
        self.proc: Optional[subprocess.Popen] = None
        self.readers: list[threading.Thread] = []
        self.state = _IDLE
        self.returncode: Optional[int] = None
        self.respawns = 0
        self.respawn_at = 0.0


def _live_group_members(pgids: Iterable[int]) -> set[int]:
    """The pgids (of ``pgids``) that still have a process in them that is not a zombie."""
    wanted = set(pgids)
    if not wanted:
        return set()
    try:
        entries = os.listdir("/proc")
    except OSError:  # no /proc: signal 0 says whether the group exists at all
        alive = set()
        for pg in wanted:
            try:
                os.killpg(pg, 0)
                alive.add(pg)
            except ProcessLookupError:
                pass
            except PermissionError:
                alive.add(pg)
        return alive
    alive = set()
    for entry in entries:
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as fh:
                stat = fh.read()
        except OSError:
            continue
        # "pid (comm) state ppid pgrp ..." — comm may contain spaces and parentheses.
        fields = stat[stat.rfind(b")") + 2:].split()
        if len(fields) < 3:
            continue
        pgrp = int(fields[2])
        if pgrp in wanted and fields[0] != b"Z":
            alive.add(pgrp)
    return alive


class Supervisor:
    """Start, watch, respawn and stop a set of child processes (see the module docstring)."""

    def __init__(self, specs: Iterable[NodeSpec], log: TextIO = sys.stdout,
                 env: Optional[dict] = None, stop_timeout_s: float = 5.0,
                 kill_timeout_s: float = 2.0, log_dir: Optional[str] = None):
        self.specs = list(specs)
        names = [s.name for s in self.specs]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"duplicate node names: {dupes}")
        if not (stop_timeout_s >= 0 and kill_timeout_s >= 0):
            raise ValueError("timeouts must be >= 0")
        self.log = log
        self.output = LineLog(log, log_dir)
        self.env = dict(os.environ if env is None else env)
        self.stop_timeout_s = float(stop_timeout_s)
        self.kill_timeout_s = float(kill_timeout_s)
        self.log_dir = log_dir
        self._children = {s.name: _Child(s) for s in self.specs}
        self._started = False
        self._stopping = False
        self._stopped: Optional[dict] = None
        #: The first stop signal :meth:`run` got (its handler only records it), else None.
        self._requested: Optional[int] = None
        #: Signals that came while stopping, one per hurry (appended by the signal handlers, consumed
        #: by _wait_groups). A list and a count, not an Event: a handler runs in the main thread
        #: between two bytecodes, and Event.set() there would deadlock on the Event's own lock
        #: whenever the signal came while the main thread was inside Event.clear() or wait().
        self._hurry: list[int] = []
        self._hurry_used = 0
        #: (name, pid) of every process ever started, in order (respawns included).
        self.history: list[tuple[str, int]] = []

    # ----------------------------------------------------------------- output
    def note(self, text: str) -> None:
        """Write a supervisor line, ``[launch] text``."""
        self.output.write(None, f"[launch] {text}\n")

    # ----------------------------------------------------------------- lifecycle
    def start(self) -> None:
        """Start every child. If one cannot be started, stop the others and re-raise. Under
        :meth:`run`, a stop signal that comes meanwhile ends the starting (run then stops the rest)."""
        if self._started:
            raise RuntimeError("Supervisor.start() called twice")
        self._started = True
        if self.log_dir:
            os.makedirs(self.log_dir, exist_ok=True)
        try:
            for child in self._children.values():
                if self._requested is not None:
                    break
                self._spawn(child)
        except BaseException:
            self.stop()
            raise

    def _spawn(self, child: _Child) -> None:
        spec = child.spec
        env = dict(self.env)
        env.update({str(k): str(v) for k, v in spec.env.items()})
        env = child_env(env)   # the child stops when this process dies (runtime/lifeline.py)
        self.output.open(spec.name)
        proc = subprocess.Popen(spec.argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, env=env, start_new_session=True)
        child.proc = proc
        child.state = _RUNNING
        child.returncode = None
        self.history.append((spec.name, proc.pid))
        reader = self.output.follow(spec.name, proc.stdout)
        child.readers = [t for t in child.readers if t.is_alive()] + [reader]

    def _reap(self, child: _Child) -> Optional[int]:
        """Return code if the child's main process has exited (and clean up its group)."""
        if child.proc is None or child.state != _RUNNING:
            return None
        rc = child.proc.poll()
        if rc is None:
            return None
        # The leader is gone: anything left in its group would be an orphan.
        if _live_group_members([child.proc.pid]):
            try:
                os.killpg(child.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        child.returncode = rc
        return rc

    def poll(self) -> list[tuple[str, int]]:
        """Children that exited since the last call, with their return codes. Starts the ones
        that are due for a respawn."""
        return [(name, rc) for name, rc, _ in self._poll()]

    def _poll(self) -> list[tuple[str, int, str]]:
        """As :meth:`poll`, each exit with the state it led to (respawn-wait, done or dead)."""
        now = time.monotonic()
        out = []
        for name, child in self._children.items():
            rc = self._reap(child)
            if rc is not None:
                spec = child.spec
                if spec.oneshot and rc == 0:
                    child.state = _DONE
                elif spec.respawn and not self._stopping and child.respawns < spec.max_respawns:
                    child.state = _RESPAWN_WAIT
                    child.respawn_at = now + spec.respawn_delay_s
                    self.note(f"node {name} exited with code {rc}; respawning in "
                              f"{spec.respawn_delay_s:g} s "
                              f"({child.respawns + 1}/{spec.max_respawns})")
                else:
                    child.state = _DEAD
                out.append((name, rc, child.state))
            if (child.state == _RESPAWN_WAIT and not self._stopping
                    and time.monotonic() >= child.respawn_at):
                child.respawns += 1
                try:
                    self._spawn(child)
                except OSError as exc:
                    self.note(f"node {name} could not be respawned: {exc}")
                    child.state = _DEAD
                    out.append((name, child.returncode, _DEAD))
        return out

    def state(self, name: str) -> str:
        """'idle', 'running', 'respawn-wait', 'done' (oneshot finished with 0) or 'dead'."""
        return self._children[name].state

    def returncode(self, name: str) -> Optional[int]:
        """Last return code of ``name``; None while it runs or before it ran."""
        child = self._children[name]
        return None if child.state == _RUNNING else child.returncode

    def respawns(self, name: str) -> int:
        return self._children[name].respawns

    def pids(self) -> dict[str, int]:
        """pid of each child that is running now."""
        return {n: c.proc.pid for n, c in self._children.items()
                if c.state == _RUNNING and c.proc is not None}

    # ----------------------------------------------------------------- teardown
    def _signal_groups(self, pgids: Iterable[int], sig: int) -> None:
        for pg in pgids:
            try:
                os.killpg(pg, sig)
            except (ProcessLookupError, PermissionError):
                pass

    def _wait_groups(self, pgids: set[int], timeout_s: float) -> set[int]:
        """Wait (bounded) until no live process is left in ``pgids``; reap our children
        meanwhile. Returns the groups still alive."""
        deadline = time.monotonic() + timeout_s
        while True:
            for child in self._children.values():
                if child.proc is not None and child.returncode is None:
                    rc = child.proc.poll()
                    if rc is not None:
                        child.returncode = rc
            alive = _live_group_members(pgids)
            if not alive or time.monotonic() >= deadline:
                return alive
            # A signal since the last hurry skips the rest of this wait. Counted, never cleared:
            # clearing a flag at the start of each wait dropped a Ctrl-C that came between two
            # steps (while the previous signal was being sent), and the user waited it out.
            if len(self._hurry) > self._hurry_used:
                self._hurry_used += 1
                return alive
            time.sleep(_WAIT_STEP_S)

    def _on_signal_while_stopping(self, signum, frame):
        self._hurry.append(signum)   # list.append: one step, safe in a handler

    def _stop_groups(self, pgids: set) -> None:
        """SIGINT, then SIGTERM, then SIGKILL to ``pgids``, each step bounded, until they are gone."""
        for sig, wait_s in ((signal.SIGINT, self.stop_timeout_s),
                            (signal.SIGTERM, self.kill_timeout_s),
                            (signal.SIGKILL, self.kill_timeout_s)):
            if not pgids:
                break
            if sig != signal.SIGINT:
                names = sorted(c.spec.name for c in self._children.values()
                               if c.proc is not None and c.proc.pid in pgids)
                self.note(f"{', '.join(names)} still running; sending {signal.Signals(sig).name}")
            self._signal_groups(pgids, sig)
            pgids = self._wait_groups(pgids, wait_s)
        if pgids:
            self.note(f"process groups {sorted(pgids)} survived SIGKILL; giving up on them")

    def stop(self) -> dict[str, int]:
        """Tear everything down (SIGINT → SIGTERM → SIGKILL to each process group, each step
        bounded). Returns ``{name: last return code}`` (negative: killed by that signal; None: a
        child that was never started, or one even SIGKILL did not end). Idempotent."""
        if self._stopped is not None:
            return dict(self._stopped)
        self._stopping = True
        handlers = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                try:
                    handlers[sig] = signal.signal(sig, self._on_signal_while_stopping)
                except (ValueError, OSError):
                    pass
        try:
            for child in self._children.values():
                if child.state == _RESPAWN_WAIT:
                    child.state = _DEAD
                self._reap(child)
            for last in (False, True):
                pgids = {c.proc.pid for c in self._children.values()
                         if c.proc is not None and c.returncode is None and c.spec.stop_last == last}
                self._stop_groups(pgids)
            for child in self._children.values():
                if child.proc is None:
                    continue
                if child.returncode is None:
                    try:
                        child.returncode = child.proc.wait(timeout=0.1)
                    except subprocess.TimeoutExpired:
                        pass
                if child.state == _RUNNING:
                    child.state = (_DONE if child.spec.oneshot and child.returncode == 0
                                   else _DEAD)
            deadline = time.monotonic() + _READER_JOIN_S
            for child in self._children.values():
                for reader in child.readers:
                    reader.join(timeout=max(0.0, deadline - time.monotonic()))
            self.output.close()
            self._stopped = {n: c.returncode for n, c in self._children.items()}
            return dict(self._stopped)
        finally:
            for sig, handler in handlers.items():
                signal.signal(sig, handler)

    # ----------------------------------------------------------------- main loop
    def run(self, until: Optional[Callable[[], Optional[int]]] = None,
            timeout_s: Optional[float] = None, early_signals: Sequence[int] = ()) -> int:
        """Start (if needed) and supervise until something ends the launch:

        - a required child dies (exits and is not respawned; for a oneshot, exits non-zero):
          ``[launch] node <name> died with exit code N``, returns 1;
        - ``until()`` returns an int: returns it;
        - ``timeout_s`` elapses: returns 124;
        - SIGINT / KeyboardInterrupt / SIGHUP: 130; SIGTERM: 143;
        - every child has ended without any of the above: 0.

        The rest are stopped in every case (``finally``). ``early_signals``: stop signals the caller's
        own handler recorded before this one took over (read once this one is installed, so none
        falls between the two); the first counts as if it had come here."""
        def on_signal(signum, frame):
            # Only record it; the loop below (and start(), between two children) looks. Raising
            # KeyboardInterrupt here, as this did, let it land anywhere in the main thread: inside
            # subprocess.Popen after the fork, that child was started but never tracked, so stop()
            # never stopped it (16 of 30 Ctrl-Cs during a start() of 30 children left one
            # running); between the try's return and the finally's first line, stop() was skipped;
            # in a __del__ or weakref callback running in the main thread, Python prints it
            # ("Exception ignored in") and drops it: a Ctrl-C lost.
            if self._stopping or self._requested is not None:
                self._hurry.append(signum)       # already ending: hurry the teardown up
            else:
                self._requested = signum

        handlers = {}
        if threading.current_thread() is threading.main_thread():
            # SIGHUP (the terminal closed) stops the launch like Ctrl-C does.
            for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
                try:
                    handlers[sig] = signal.signal(sig, on_signal)
                except (ValueError, OSError):
                    pass
        if early_signals and self._requested is None:
            self._requested = early_signals[0]
            self._hurry.extend(early_signals[1:])   # a second early Ctrl-C hurries the stop, as later
        t0 = time.monotonic()
        try:
            if not self._started:
                self.start()
            while True:
                if self._requested is not None:
                    name = signal.Signals(self._requested).name
                    if self._requested == signal.SIGTERM:
                        self.note(f"terminated ({name}); stopping all nodes")
                        return EXIT_SIGTERM
                    self.note(f"interrupted ({name}); stopping all nodes")
                    return EXIT_SIGINT
                for name, rc, outcome in self._poll():
                    child = self._children[name]
                    if outcome == _RESPAWN_WAIT:
                        pass  # _poll said so
                    elif outcome == _DONE:
                        self.note(f"{name} finished")
                    elif child.spec.required:
                        extra = (f" (respawn limit {child.spec.max_respawns} reached)"
                                 if child.spec.respawn else "")
                        self.note(f"node {name} died with exit code {rc}{extra}; "
                                  "stopping the others")
                        return EXIT_NODE_DIED
                    else:
                        self.note(f"node {name} exited with code {rc} (not required; "
                                  "continuing)")
                if until is not None:
                    verdict = until()
                    if verdict is not None:
                        return int(verdict)
                if all(c.state in (_DONE, _DEAD) for c in self._children.values()):
                    self.note("all nodes have ended")
                    return EXIT_OK
                if timeout_s is not None and time.monotonic() - t0 >= timeout_s:
                    self.note(f"timeout: {timeout_s:g} s elapsed; stopping all nodes")
                    return EXIT_TIMEOUT
                time.sleep(POLL_PERIOD_S)
        except KeyboardInterrupt:   # not from the handlers above (e.g. run() outside the main thread)
            self.note("interrupted (SIGINT); stopping all nodes")
            return EXIT_SIGINT
        finally:
            self._stopping = True   # from here on a signal only hurries the teardown
            try:
                codes = self.stop()
                if codes:
                    self.note("exit codes: " + ", ".join(f"{n}={c}" for n, c in codes.items()))
            finally:
                for sig, handler in handlers.items():
                    signal.signal(sig, handler)
