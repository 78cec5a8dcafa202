"""Helpers shared by the tests that run the node graph as real processes: starting the launcher or
a node, stopping a process group, and an observer rclpy participant with its own context on a private domain."""
import fcntl
import math
import os
import signal
import tempfile
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.signals import SignalHandlerOptions

ROOT = Path(__file__).resolve().parents[1]

# DDS domains a test process may take. Fast DDS maps a domain to UDP ports 7400 + 250 * id + ...,
# which stay below 65535 up to id 232.
_DOMAINS = range(1, 233)
_held = []                     # the lock files of the domains this process holds, open until it exits


def claim_domain() -> int:
    """A ROS_DOMAIN_ID that no other test process on this machine holds.

    Each domain has a lock file in the temp directory; the first one this process can lock
    exclusively is its own until the process exits (the kernel drops the lock then, however the
    process ends). Test modules call this once at import, so parallel pytest runs, a stress loop
    and a developer's demo on another checkout never share a domain by chance."""
    for domain in _DOMAINS:
        f = open(os.path.join(tempfile.gettempdir(), f"origami_arm_vs_test_domain_{domain}.lock"), "a")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _held.append(f)
        return domain
    raise RuntimeError(f"every test DDS domain {_DOMAINS.start}..{_DOMAINS.stop - 1} is held by another process")


def ros_env(domain_id: int, **extra) -> dict:
    """A child process's environment: DDS on loopback, a private domain, this checkout importable."""
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain_id),
                PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), **extra)


def goal_pose(u: float, v: float, yaw_deg: float):
    """A goal_pose message: pixel position (u, v), heading as a rotation about z (msg_defs/README.md, goal_pose)."""
    from geometry_msgs.msg import PoseStamped

    from origami_arm_vs.tool.gesture import yaw_quaternion

    msg = PoseStamped()
    msg.pose.position.x, msg.pose.position.y = float(u), float(v)
    q = msg.pose.orientation
    q.x, q.y, q.z, q.w = yaw_quaternion(math.radians(yaw_deg))
    return msg


def start_node(node: str, overrides: dict, tmp: Path, log, domain_id: int) -> subprocess.Popen:
    """Start one node with config/params.yaml plus node-specific overrides. A ``-p`` override
    counts as a wildcard and loses against the file's node section, so the overrides go into a
    params file of their own under ``tmp``."""
    import yaml

    params = yaml.safe_load((ROOT / "config" / "params.yaml").read_text())
    params.setdefault(node, {"ros__parameters": {}})["ros__parameters"].update(overrides)
    path = tmp / f"{node}_{len(list(tmp.glob(node + '_*')))}.yaml"
    path.write_text(yaml.safe_dump(params))
    return subprocess.Popen([sys.executable, "-m", f"origami_arm_vs.nodes.{node}", "--ros-args",
                             "--params-file", str(path)], env=ros_env(domain_id), stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)


def run_to_exit(node: str, overrides: dict, tmp: Path, domain_id: int, timeout_s: float = 30.0) -> tuple[int, str]:
    """Start ``node`` as :func:`start_node` does and wait (bounded) for it to end by itself: its
    exit code and its log, for tests of a refused start-up."""
    log_path = tmp / f"{node}_run_to_exit.log"
    with open(log_path, "w") as log:
        proc = start_node(node, overrides, tmp, log, domain_id)
        try:
            rc = proc.wait(timeout=timeout_s)
        finally:
            stop_group(proc)
    return rc, log_path.read_text()


def start_launcher(profile: str, domain_id: int, log, *args: str) -> subprocess.Popen:
    """``origami_arm_vs.runtime.launch --profile <profile> --domain-id <domain_id> <args>`` from this
    checkout, as users run it, in its own process group (stop it with :func:`stop_group`)."""
    return subprocess.Popen([sys.executable, "-m", "origami_arm_vs.runtime.launch", "--profile", profile,
                             "--domain-id", str(domain_id), *args], cwd=ROOT, env=ros_env(domain_id),
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def alive_with(marker: str) -> list[int]:
    """Live (not zombie) pids whose command line mentions ``marker`` (e.g. a test's private params
    file): how a test finds every process a launch started, wherever it was reparented."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if marker in (d / "cmdline").read_bytes().decode(errors="ignore"):
                    if (d / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                        pids.append(int(d.name))
            except OSError:
                continue
    return pids


def stop_group(proc: subprocess.Popen, timeout_s: float = 20.0) -> None:
    """SIGINT to the process group started with start_new_session=True; SIGKILL if it lingers."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)


def stop_and_check_gone(proc: subprocess.Popen, marker: str, timeout_s: float = 5.0) -> None:
    """stop_group, then wait (bounded) until no process whose command line holds ``marker`` (its
    params file) is left, and fail if one is."""
    stop_group(proc)
    deadline = time.monotonic() + timeout_s
    while alive_with(marker) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert alive_with(marker) == [], "processes left behind"


class NodeProcess:
    """One node as a separate process (own session) with config/params.yaml alone, its stdout+stderr
    captured to a file (start_node: the same with overrides in a params file of their own)."""

    def __init__(self, name: str, domain: int, tmp_path: Path):
        self.name = name
        self.log_path = tmp_path / f"{name}.log"
        env = dict(os.environ)
        env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   ROS_LOG_DIR=str(tmp_path / "ros_log"), PYTHONUNBUFFERED="1",
                   RCUTILS_LOGGING_BUFFERED_STREAM="0", RCUTILS_COLORIZED_OUTPUT="0",
                   PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
        env.pop("ROS_STATIC_PEERS", None)
        self._fh = open(self.log_path, "wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", f"origami_arm_vs.nodes.{name}", "--ros-args",
             "--params-file", str(ROOT / "config" / "params.yaml")],
            cwd=str(ROOT), env=env, stdin=subprocess.DEVNULL, stdout=self._fh, stderr=subprocess.STDOUT,
            start_new_session=True)
        self.returncode: int | None = None

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log(self) -> str:
        self._fh.flush()
        return self.log_path.read_text(encoding="utf-8", errors="replace")

    def stop(self) -> int:
        """SIGINT, wait, then SIGKILL: the node's whole process group is gone afterwards."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout=8.0)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)  # stragglers of the group, if any
        except (ProcessLookupError, PermissionError):
            pass
        if self.proc.poll() is None:
            self.proc.kill()
        self.returncode = self.proc.wait(timeout=5.0)
        self._fh.close()
        return self.returncode


class Observer:
    """An rclpy node in its own context (never the default one) that tests spin in bounded steps."""

    def __init__(self, domain_id: int, name: str):
        self.ctx = rclpy.context.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.received: dict[str, list] = {}   # topic → messages, for record()

    def spin_for(self, seconds: float, stop=lambda: False, alive=None, log=None) -> None:
        """Spin until ``stop()`` or ``seconds`` pass; with ``alive`` (a Popen) fail if it exited."""
        end = time.monotonic() + seconds
        while time.monotonic() < end and not stop():
            self.executor.spin_once(timeout_sec=0.05)
            if alive is not None:
                assert alive.poll() is None, "the launcher exited:\n" + (log.read_text()[-3000:] if log else "")

    def send_until_accepted(self, pub, goal, statuses: list, tries: int, alive=None, log=None) -> None:
        """Wait (up to 20 s) until the reference generator is discovered — it subscribes ``pub``
        and publishes ``goal_status`` — then publish ``goal`` every 2 s (bounded) until a
        GoalStatus with accepted=1 arrives: discovery may still be under way for the first one, as
        the launcher's --goal also allows for."""
        self.spin_for(20, lambda: pub.get_subscription_count() > 0 and self.node.count_publishers("goal_status") > 0)
        for _ in range(tries):
            pub.publish(goal)
            self.spin_for(2, lambda: any(st["accepted"] for st in statuses), alive, log)
            if any(st["accepted"] for st in statuses):
                return

    def record(self, msg_type, topic: str, qos) -> list:
        box = self.received.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, box.append, qos)
        return box

    def publisher(self, msg_type, topic: str, qos):
        return self.node.create_publisher(msg_type, topic, qos)

    def spin_until(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        for _ in range(100_000):
            if predicate():
                return True
            if time.monotonic() >= deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def wait_matched(self, publishers, proc: NodeProcess, timeout_s: float = 15.0) -> None:
        ok = self.spin_until(lambda: not proc.alive() or all(p.get_subscription_count() > 0 for p in publishers),
                             timeout_s)
        assert proc.alive(), f"{proc.name} exited during start-up:\n{proc.log()}"
        assert ok, f"{proc.name} did not subscribe to {[p.topic_name for p in publishers]} within {timeout_s} s"

    def send(self, pub, msgs, pause_s: float = 0.03) -> None:
        for m in msgs:
            pub.publish(m)
            self.spin_for(pause_s)

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


PHASE_SETTLING, PHASE_HOLDING, STATUS_HOLD = 2, 4, 5   # Reference.PHASE_*, ControllerState.STATUS_HOLD


def growth_end(reference: list):
    """Monotonic time of the first reference in phase HOLDING (growth done), or None.
    ``reference``: [(t, decoded Reference)]."""
    return next((t for t, r in reference if r["phase"] == PHASE_HOLDING), None)


def hold_start(reference: list, state: list):
    """Monotonic time the servo first held (the tip alignment done) after growth ended, or None.
    ``state``: [(t, decoded ControllerState)]."""
    g = growth_end(reference)
    return next((t for t, c in state if g is not None and t > g and c["status"] == STATUS_HOLD), None)


def judge_on_truth(seen: dict, goal_uv: tuple, measure_s: float = 2.0) -> dict:
    """What the user judges, from the simulator's ground truth (``sim/ground_truth`` ModuleArcs) of a
    run that reached the hold: the shape each module grew to — module 1 over the ``measure_s``
    before growth ended, module 2 from when its reference stood still (SETTLING) to the end of
    growth: ``e_s_percent`` (|s − s*| / s*, %) and ``e_kappa_s_rad`` (|κ − κ*|·s*) — and the true
    tip's mean distance (px) from the goal over the last ``measure_s`` of holding. ``seen`` holds
    "reference", "truth", "state" as [(t, decoded)] and "desired" as [decoded DesiredShape]."""
    from origami_arm_vs.model.arc import Arc, Pose

    ref, truth, desired = seen["reference"], seen["truth"], seen["desired"][-1]
    t_grown, t_hold = growth_end(ref), hold_start(ref, seen["state"])
    end = max(t for t, _ in truth)
    window = [tr for t, tr in truth if t > end - measure_s and t > t_hold]
    t_settle = next(t for t, r in ref if r["active"] == 1 and r["phase"] == PHASE_SETTLING)
    grown = [[tr for t, tr in truth if t_grown - measure_s < t < t_grown],
             [tr for t, tr in truth if t_settle < t < t_grown]]
    # Sample counts, not tolerances: the ground truth comes at the simulator's state rate, which a
    # loaded machine lowers (CI: 9 in 2 s).
    assert len(window) >= 5 and min(map(len, grown)) >= 5, (len(window), [len(g) for g in grown])
    rows = {}
    for i in range(2):
        s_star, k_star = desired["s_star"][i], desired["kappa_star"][i]
        s = sum(tr["s"][i] for tr in grown[i]) / len(grown[i])
        k = sum(tr["kappa"][i] for tr in grown[i]) / len(grown[i])
        rows[f"module{i + 1}"] = {"e_s_percent": 100.0 * abs(s - s_star) / s_star,
                                  "e_kappa_s_rad": abs(k - k_star) * s_star}
    # The true tip: the end of the last true image arc (its position is the imaged backbone point).
    tips = [Arc(Pose(tr["base_u"][-1], tr["base_v"][-1], tr["base_psi"][-1]), tr["s"][-1], tr["kappa"][-1]).tip()
            for tr in window]
    rows["tip_error_px"] = sum(math.hypot(p.u - goal_uv[0], p.v - goal_uv[1]) for p in tips) / len(tips)
    return rows
