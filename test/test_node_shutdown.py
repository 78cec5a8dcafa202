"""Every node, run alone, exits within 2 s of Ctrl-C (SIGINT), 20 times in a row; also of SIGTERM
(issue 13). Real node processes, real rclpy and Fast DDS on loopback, no mocks.

Each node of profiles.ALL_NODES runs as users run it (``python -m origami_arm_vs.nodes.<name>
--ros-args --params-file <config/params.yaml plus what it needs to run alone>``) in its own process
and its own DDS domain; the eight run side by side per iteration to keep the file short, and all
eight are signalled at once (their teardowns share the 2 cores: harder than one node alone). A node
is signalled only once it is really up: it has logged spin()'s SPINNING_LINE (debug, enabled for
its logger), i.e. its constructor has returned and the executor is about to take callbacks (a
signal during the imports is another test). Waiting for DDS discovery instead would add up to 3 s
per iteration (Fast DDS announcement period). Each run must end within EXIT_BUDGET_S of the signal
(measured here, from the kill() to the reaped exit), with spin()'s clean exit code 0 (it returns 0
for a shutdown request) and no "Traceback" in its output.
"""
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from rosgraph import ROOT, claim_domain

from origami_arm_vs.nodes.common import SPINNING_LINE
from origami_arm_vs.runtime.profiles import ALL_NODES

pytestmark = pytest.mark.ros

#: Issue 13: a node is gone within 2 s of the signal.
EXIT_BUDGET_S = 2.0
#: How long a run that missed the budget is still waited for, so the report says how late it was.
LATE_WAIT_S = 6.0
#: Start-up of eight nodes at once on a 2-core machine (imports, DDS discovery) is a few seconds.
STARTUP_TIMEOUT_S = 45.0
#: The per-iteration counts of issue 13: 20 Ctrl-C in a row; a SIGTERM takes the same path in spin().
SIGINT_RUNS = 20
SIGTERM_RUNS = 3

#: One private domain per node, so eight nodes side by side are each "alone".
DOMAINS = {name: claim_domain() for name in ALL_NODES}


def _overrides(tmp: Path) -> dict:
    """What each node needs, on top of config/params.yaml, to run alone on this machine."""
    from test_capture import write_rendered_video

    video = write_rendered_video(tmp / "arm.avi", n_frames=10, fps=10.0)
    return {
        # A looping file: the capture thread keeps publishing frames until the stop (a file that
        # ends would end the node by itself; no camera device here).
        "camera_capture": {"video_device": str(video), "loop_file": True, "file_wait_subscribers": 0,
                           "framerate": 10.0},
        # No board here: the driver must stay up and retry opening the port.
        "tendon_driver": {"serial_port": str(tmp / "no_tendon_board")},
        # 0 = a free port on 127.0.0.1 (the default 8080 may be another launch's).
        "reference_tool": {"http_port": 0},
    }


def _params_files(tmp: Path) -> dict:
    overrides = _overrides(tmp)
    files = {}
    for name in ALL_NODES:
        params = yaml.safe_load((ROOT / "config" / "params.yaml").read_text())
        params.setdefault(name, {"ros__parameters": {}})["ros__parameters"].update(overrides.get(name, {}))
        files[name] = tmp / f"{name}_params.yaml"
        files[name].write_text(yaml.safe_dump(params))
    return files


def _env(domain: int, tmp: Path) -> dict:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain),
               ROS_LOG_DIR=str(tmp / "ros_log"), PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0",
               RCUTILS_COLORIZED_OUTPUT="0",
               PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    env.pop("ROS_STATIC_PEERS", None)
    return env


class _Run:
    """One node process of one iteration, its output in a file."""

    def __init__(self, name: str, params: Path, tmp: Path, iteration: int):
        self.name = name
        self.log_path = tmp / f"{name}_{iteration}.log"
        self._fh = open(self.log_path, "wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", f"origami_arm_vs.nodes.{name}", "--ros-args", "--params-file", str(params),
             "--log-level", f"{name}:=debug"],   # for SPINNING_LINE
            cwd=str(ROOT), env=_env(DOMAINS[name], tmp), stdin=subprocess.DEVNULL, stdout=self._fh,
            stderr=subprocess.STDOUT, start_new_session=True)
        self.signalled_at: float | None = None
        self.exit_s: float | None = None

    def output(self) -> str:
        self._fh.flush()
        return self.log_path.read_text(encoding="utf-8", errors="replace")

    def kill_group(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait(timeout=5.0)
        self._fh.close()


def _wait_up(runs: dict, timeout_s: float) -> None:
    """Return once every node of ``runs`` has logged spin()'s SPINNING_LINE (constructed, executor
    about to take callbacks); fail with its output if one exits first or the time runs out."""
    pending = set(runs)
    deadline = time.monotonic() + timeout_s
    for _ in range(int(timeout_s / 0.02) + 1):
        for name in sorted(pending):
            run = runs[name]
            out = run.output()
            if f"[{name}]: {SPINNING_LINE}" in out:
                pending.discard(name)
            else:
                assert run.proc.poll() is None, \
                    f"{name} exited ({run.proc.returncode}) during start-up:\n{out[-3000:]}"
        if not pending or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert not pending, "not up within {:g} s: {}\n{}".format(
        timeout_s, sorted(pending), "\n".join(f"--- {n}\n{runs[n].output()[-2000:]}" for n in sorted(pending)))


def _one_iteration(sig: int, iteration: int, files: dict, tmp: Path) -> dict:
    """Start every node, wait until all are up, signal all, and return name → seconds to exit.
    Fails at the first run outside the criteria, naming node, iteration, time and output tail."""
    runs = {}
    try:
        for name in ALL_NODES:
            runs[name] = _Run(name, files[name], tmp, iteration)
        _wait_up(runs, STARTUP_TIMEOUT_S)
        for run in runs.values():
            assert run.proc.poll() is None, \
                f"{run.name} exited ({run.proc.returncode}) before the signal:\n{run.output()[-3000:]}"
        for run in runs.values():
            run.signalled_at = time.monotonic()
            os.kill(run.proc.pid, sig)
        deadline = time.monotonic() + LATE_WAIT_S
        for _ in range(int(LATE_WAIT_S / 0.005) + 1):
            waiting = [r for r in runs.values() if r.exit_s is None]
            for run in waiting:
                if run.proc.poll() is not None:
                    run.exit_s = time.monotonic() - run.signalled_at
            if not waiting or time.monotonic() > deadline:
                break
            time.sleep(0.005)
        problems = []
        for run in runs.values():
            out = run.output()
            took = "not within {:g} s".format(LATE_WAIT_S) if run.exit_s is None else f"{run.exit_s:.3f} s"
            if run.exit_s is None or run.exit_s > EXIT_BUDGET_S or run.proc.returncode != 0 or "Traceback" in out:
                problems.append(f"{run.name}, iteration {iteration} ({signal.Signals(sig).name}): exit after {took}, "
                                f"code {run.proc.returncode}; output tail:\n{out[-2500:]}")
        assert not problems, "\n\n".join(problems)
        return {name: run.exit_s for name, run in runs.items()}
    finally:
        for run in runs.values():
            run.kill_group()


@pytest.mark.parametrize("sig,iterations", [(signal.SIGINT, SIGINT_RUNS), (signal.SIGTERM, SIGTERM_RUNS)],
                         ids=["SIGINT", "SIGTERM"])
def test_every_node_alone_exits_within_2s_of_the_signal(tmp_path, sig, iterations):
    files = _params_files(tmp_path)
    latencies = {name: [] for name in ALL_NODES}
    for i in range(iterations):
        for name, s in _one_iteration(sig, i, files, tmp_path).items():
            latencies[name].append(s)
    print(f"\n{signal.Signals(sig).name}, {iterations} runs per node: exit after signal, median / max (s)")
    for name, xs in latencies.items():
        print(f"  {name:20s} {statistics.median(xs):.3f} / {max(xs):.3f}")
