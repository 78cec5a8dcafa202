"""``make soak``: the fault soak on the sim graph — random goals, faults while the arm grows, invariants.

Each graph is the sim profile started by the launcher as a user starts it (one process per node,
Fast DDS on loopback — UDP only, see :data:`UDP_PROFILE` — its own ROS_DOMAIN_ID), with
``--respawn`` for the nodes a fault kills, and the simulator's direct marker poses from a 15 Hz
camera (``render_images: false``: four graphs fit on two cores; the image path's tracker is covered
by the image acceptance tests). The last graph (``--hil-graphs``) runs the hil profile instead:
tendon_driver talks over a pty to the board emulator, which a ``kill_board`` fault kills (SIGKILL)
and the launcher restarts with its positions (a board power cycle, absolute encoders). Graphs run
side by side, one worker process each; a graph's simulated time is its wall time.

A worker sends random goals the true arm can reach (evaluation/scenario.random_reachable_goals),
one after another, each from where the last left the arm. While a goal grows it injects up to
six faults, 10 s apart (evaluation/soak.make_fault): a camera fault through ``sim/fault``, a SIGKILL
of a node or of the board emulator (the launcher respawns it), or 1 s of malformed messages at 100 Hz
on every input. A
goal is *reached* when the servo holds (ControllerState HOLD, reference phase HOLDING) with the
measured tip within 3 px and 1° for 1 s, *failed with a reason* when goal_status refuses it. A goal
is sent again once, as a user would click again, when a node says so on /diagnostics (a respawned
arc_fitter: "send the goal again"), when the reference generator is idle (a respawned one has lost
the goal), or 90 s after its last fault; still not reached after that, or 15 s after the soak's end,
it is *not recovered*. No fault is injected in the last 75 s. Every fault
takes the outcome of the goal it hit.

Recorded: every tendons/command, the simulator's true tendons/state, every ControllerState,
/diagnostics (by each status's header stamp: when the node said it), sim/fault_events. The invariants are
evaluation/soak.py's functions of those. Writes ``<out>/soak.json`` and ``<out>/report.md``; exit 0
only when the soak passes (every invariant 0, every fault recovered from, ≥ 50 faults).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from origami_arm_vs.evaluation import soak

ROOT = Path(__file__).resolve().parents[2]
GRAPH_NODES = ("arm_simulator", "arc_fitter", "reference_generator", "servo_controller")
PHASE_HOLDING, STATUS_HOLD = 4, 5
TIP_TOL_PX, TIP_TOL_DEG, HOLD_S = 3.0, 1.0, 1.0
#: A goal (shrinking back, growing two modules, aligning) takes 60–100 s undisturbed.
RESEND_AFTER_S, GIVE_UP_AFTER_S = 90.0, 120.0
CAMERA_HZ = 15.0
#: No fault after this long before the end (s): the last ones get time to be recovered from; a goal
#: still running ``END_GRACE_S`` after the end is cut: its faults count as not recovered from.
LAST_FAULT_BEFORE_END_S, END_GRACE_S = 75.0, 15.0
GARBAGE_COMMAND = (math.nan, 1e300, -math.inf)   #: 3 values: no servo sends that many (it sends 2N)
FAULT_TIMES_S = (5.0, 15.0, 25.0, 35.0, 45.0, 55.0)      # into a goal (jittered ±2 s), while it grows
#: No images in these graphs, and nodes killed with SIGKILL: UDP on loopback only, no shared memory
#: (a respawned node once came back deaf on a stale shared-memory port; config/fastdds_localhost_udp.xml).
UDP_PROFILE_KEY, UDP_PROFILE = "FASTRTPS_DEFAULT_PROFILES_FILE", ROOT / "config" / "fastdds_localhost_udp.xml"


def _sim_config(params: dict):
    """The simulated rig of ``params`` (a ROS params file's dict), as arm_simulator builds it."""
    from origami_arm_vs.parameters import from_parameters
    from origami_arm_vs.sim.pinhole import CameraPose
    from origami_arm_vs.sim.simulator import SIMULATOR_PARAMETERS, SimConfig

    prm = {p.name: p.default for p in SIMULATOR_PARAMETERS}
    for key in ("/**", "arm_simulator"):
        prm.update((params.get(key) or {}).get("ros__parameters", {}))
    prm = {k: tuple(v) if isinstance(v, list) else v for k, v in prm.items()}
    return from_parameters(SimConfig, prm, n_modules=prm["n_modules"], camera_pose=from_parameters(CameraPose, prm),
                           latency_s=(prm["latency_min_s"], prm["latency_max_s"]))


def _pids(match) -> list[int]:
    """Pids of the processes for which ``match(ppid, argv)`` holds (``argv``: the command line's
    arguments as bytes)."""
    out = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            ppid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except (OSError, ValueError, IndexError):
            continue
        if match(ppid, argv):
            out.append(int(pid))
    return out


def _children(parent: int, needle: bytes) -> list[int]:
    """Pids of ``parent``'s child processes with ``needle`` in an argument."""
    return _pids(lambda ppid, argv: ppid == parent and any(needle in a for a in argv))


def _process_evidence(pids: list[int]) -> str:
    """What a process that stopped answering is doing, for the report: its state, CPU time and each
    thread's kernel wait channel, plus a ``py-spy dump`` when py-spy is on PATH (not a dependency)."""
    if not pids:
        return "process: none"
    out = []
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            tick = os.sysconf("SC_CLK_TCK")
            threads = sorted(Path(f"/proc/{pid}/task").iterdir())
            waits = [f"{t.name}:{(t / 'wchan').read_text().strip() or '-'}" for t in threads]
            out.append(f"pid {pid} state {fields[0]}, cpu {(int(fields[11]) + int(fields[12])) / tick:.1f} s, "
                       f"{len(threads)} threads, wchan {' '.join(waits)}")
        except (OSError, IndexError, ValueError) as exc:
            out.append(f"pid {pid}: /proc unreadable ({exc})")
        spy = shutil.which("py-spy")
        if spy:
            try:
                dump = subprocess.run([spy, "dump", "--pid", str(pid)], capture_output=True, text=True, timeout=20)
                out.append("py-spy: " + " | ".join(line.strip() for line in dump.stdout.splitlines()[:40]))
            except (OSError, subprocess.TimeoutExpired) as exc:
                out.append(f"py-spy failed: {exc}")
    return "; ".join(out)


def _node_pids(name: str, marker: str) -> list[int]:
    """Pids of node ``name`` of the graph whose parameter file ``marker`` is on its command line."""
    module = f"origami_arm_vs.nodes.{name}".encode()
    return _pids(lambda _, argv: module in argv and any(marker.encode() in a for a in argv))


class Monitor:
    """The worker's rclpy participant: records the streams, sends goals, faults and garbage."""

    def __init__(self, domain: int, garbage: bool = False):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped, PoseStamped
        from origami_arm_vs_msgs.msg import (ControllerState, Features, GoalStatus, MarkerPoses, Reference, SimFault,
                                             TipOffsetStatus)
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from origami_arm_vs.nodes.common import LATCHED_QOS, RELIABLE_QOS, GraphNode, make_executor, stamp_to_s

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        # The nodes' kind of node and executor (doc/design.md §5, Executor): the monitor shares the
        # two cores with the graphs it watches, so it costs them what a node of theirs would.
        self.node = GraphNode("soak_monitor", context=self.ctx)
        self.executor = make_executor(context=self.ctx)   # the nodes' executor (doc/design.md §5, Executor)
        self.executor.add_node(self.node)
        self.commands, self.states, self.controller, self.diags, self.fault_events = [], [], [], [], []
        self.goal_status, self.tip_accepted, self.phase = [], False, None
        self.msg = dict(PoseStamped=PoseStamped, SimFault=SimFault, MarkerPoses=MarkerPoses, Features=Features,
                        Reference=Reference, Float64MultiArray=Float64MultiArray, JointState=JointState,
                        PointStamped=PointStamped)
        n = self.node
        now = time.monotonic
        if garbage:   # the garbage sender records nothing (it would hear its own garbage)
            self.goal_pub = n.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS)
            self._garbage_publishers()
            return
        n.create_subscription(Float64MultiArray, "tendons/command",
                              lambda m: self.commands.append((now(), list(m.data))), RELIABLE_QOS)
        n.create_subscription(JointState, "tendons/state", lambda m: self.states.append(list(m.position)), RELIABLE_QOS)

        def on_cs(m):
            self.controller.append({"wall": now(), "stamp": stamp_to_s(m.header.stamp),
                                    "measurement_stamp": stamp_to_s(m.measurement_stamp), "status": int(m.status),
                                    "updated": bool(m.updated), "tip_valid": bool(m.tip_valid),
                                    "tip_error_px": float(m.tip_error_px), "tip_error_deg": float(m.tip_error_deg)})
        n.create_subscription(ControllerState, "controller_state", on_cs, RELIABLE_QOS)
        self.asked_again_at = -math.inf   # when a node last said "send the goal again"

        def on_diag(m):
            for s in m.status:
                # Judged by the status's own stamp (the sender's clock, the same system clock as
                # the injection's): when the node said it, not when this busy monitor got to it.
                self.diags.append((stamp_to_s(m.header.stamp), s.name,
                                   s.level[0] if isinstance(s.level, bytes) else int(s.level)))
                if "send the goal again" in s.message:
                    self.asked_again_at = now()
        n.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        n.create_subscription(SimFault, "sim/fault_events",
                              lambda m: self.fault_events.append((int(m.kind), stamp_to_s(m.header.stamp),
                                                                  float(m.duration_s))), RELIABLE_QOS)
        n.create_subscription(GoalStatus, "goal_status",
                              lambda m: self.goal_status.append((now(), bool(m.accepted), int(m.reason),
                                                                 float(m.goal_u), float(m.goal_v))), RELIABLE_QOS)
        self.idle_at = None      # since when the phase has been IDLE (monotonic s)

        def on_ref(m):
            if int(m.phase) == 0 and self.phase != 0:
                self.idle_at = now()
            self.phase = int(m.phase)
        n.create_subscription(Reference, "reference", on_ref, RELIABLE_QOS)

        def on_tip(m):
            self.tip_accepted = self.tip_accepted or bool(m.accepted)
        n.create_subscription(TipOffsetStatus, "tip_offset_status", on_tip, LATCHED_QOS)
        self.goal_pub = n.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS)
        self.fault_pub = n.create_publisher(SimFault, "sim/fault", RELIABLE_QOS)
    def _garbage_publishers(self) -> None:
        from geometry_msgs.msg import PointStamped, PoseStamped
        from origami_arm_vs_msgs.msg import Features, MarkerPoses, Reference
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from origami_arm_vs.nodes.common import RELIABLE_QOS, SENSOR_QOS

        n = self.node
        self.garbage_pubs = [
            (n.create_publisher(MarkerPoses, "markers", SENSOR_QOS), self._bad_markers),
            (n.create_publisher(Features, "features", SENSOR_QOS), self._bad_features),
            (n.create_publisher(Reference, "reference", RELIABLE_QOS), self._bad_reference),
            (n.create_publisher(Float64MultiArray, "tendons/command", RELIABLE_QOS),
             lambda: Float64MultiArray(data=list(GARBAGE_COMMAND))),
            (n.create_publisher(JointState, "tendons/state", RELIABLE_QOS), lambda: JointState(position=[math.nan])),
            (n.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS), self._bad_goal),
            (n.create_publisher(PointStamped, "tip_click", RELIABLE_QOS), self._bad_click),
        ]

    # Malformed messages: each is one a subscriber must refuse whole (non-finite, wrong sizes).
    def _bad_markers(self):
        m = self.msg["MarkerPoses"]()
        m.marker_side_mm, m.base_detected, m.ee_detected, m.ee_u = math.nan, True, True, math.inf
        return m

    def _bad_features(self):
        m = self.msg["Features"]()
        m.s, m.kappa, m.ee_valid = math.nan, math.inf, True
        return m

    def _bad_reference(self):
        m = self.msg["Reference"]()
        m.s_ref, m.kappa_ref = math.nan, math.inf
        return m

    def _bad_goal(self):
        m = self.msg["PoseStamped"]()
        m.pose.position.x, m.pose.orientation.w = math.nan, math.nan
        return m

    def _bad_click(self):
        m = self.msg["PointStamped"]()
        m.point.x = math.nan
        return m

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def goal(self, pose) -> None:
        from origami_arm_vs.tool.gesture import yaw_quaternion

        m = self.msg["PoseStamped"]()
        m.header.frame_id = "camera_color_optical_frame"
        m.pose.position.x, m.pose.position.y = float(pose.u), float(pose.v)
        q = m.pose.orientation
        q.x, q.y, q.z, q.w = yaw_quaternion(pose.psi)
        self.goal_pub.publish(m)

    def camera_fault(self, f: soak.PlannedFault) -> None:
        from origami_arm_vs.sim import faults

        kind = {v: k for k, v in faults.KINDS.items()}[f.kind]
        self.fault_pub.publish(self.msg["SimFault"](kind=kind, duration_s=f.duration_s, value=f.value))

    def garbage(self, seconds: float, rate_hz: float = 100.0) -> int:
        sent, end = 0, time.monotonic() + seconds
        while time.monotonic() < end:
            for pub, make in self.garbage_pubs:
                pub.publish(make())
                sent += 1
            self.spin(1.0 / rate_hz)
        return sent

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def run_graph(graph: int, domain: int, run_s: float, seed: int, out: Path, profile: str = "sim") -> dict:
    """One graph's soak (see the module docstring) with the launcher's ``profile`` (sim or hil);
    returns its :class:`soak.GraphResult` as a dict."""
    from origami_arm_vs.evaluation.scenario import random_reachable_goals

    rng = np.random.default_rng(seed)
    work = Path(tempfile.mkdtemp(prefix=f"soak_g{graph}_"))
    params = yaml.safe_load((ROOT / "config" / "params.yaml").read_text())
    # A 15 Hz camera (a common rig's rate, and half the work per graph: more graphs fit on two cores).
    # The plant is integrated at 50 Hz (the servo runs at 10 Hz): four graphs on two cores.
    overlay = {"arm_simulator": {"ros__parameters": {"render_images": False, "seed": seed,
                                                     "camera_rate_hz": CAMERA_HZ, "step_rate_hz": 50.0}},
               # The frozen-camera check as on a real camera (the marker noise never repeats).
               "arc_fitter": {"ros__parameters": {"tip_offset_file": str(work / "tip_offset.yaml"),
                                                  "frozen_frames": 2}}}
    overlay_file = work / f"soak_graph{graph}.yaml"
    overlay_file.write_text(yaml.safe_dump(overlay))
    for k, v in overlay.items():
        params.setdefault(k, {"ros__parameters": {}})["ros__parameters"].update(v["ros__parameters"])
    sim_cfg = _sim_config(params)
    servo = params.get("servo_controller", {}).get("ros__parameters", {})
    v_max = float(servo.get("v_max_mm_s", 8.0))
    max_age = float(servo.get("max_measurement_age_s", 0.5))
    lo, hi = sim_cfg.geometry.length_min_mm, sim_cfg.geometry.length_max_mm
    goals = random_reachable_goals(sim_cfg, 60, seed)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain))
    env[UDP_PROFILE_KEY] = str(UDP_PROFILE)
    os.environ[UDP_PROFILE_KEY] = str(UDP_PROFILE)     # the monitor below: before its participant exists
    log = open(out / f"graph{graph}_launch.log", "w")
    hil = profile == "hil"
    respawn = soak.KILLED_NODES + ((soak.BOARD_CHILD,) if hil else ())
    launcher = subprocess.Popen(
        [sys.executable, "-m", "origami_arm_vs.runtime.launch", "--profile", profile, "--params", str(overlay_file),
         "--skip", "reference_tool,marker_tracker", "--respawn", ",".join(respawn),
         "--domain-id", str(domain)], env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    mon = Monitor(domain)
    garbage = subprocess.Popen([sys.executable, "-m", "origami_arm_vs.evaluation.soak_run", "--garbage-sender",
                                str(domain)], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    res = soak.GraphResult(graph=graph, sim_s=0.0)
    if hil:
        res.notes.append(f"graph {graph}: hil profile (tendon_driver over a pty to the board emulator)")
    fault_kinds = soak.HIL_FAULT_KINDS if hil else soak.FAULT_KINDS
    t_start = time.monotonic()
    try:
        deadline = t_start + 90.0
        while time.monotonic() < deadline and not (mon.tip_accepted and mon.controller):
            mon.spin(0.2)
            if launcher.poll() is not None:
                raise RuntimeError(f"graph {graph}: the launcher ended ({launcher.returncode}) before the graph was up")
        if not (mon.tip_accepted and mon.controller):
            raise RuntimeError(f"graph {graph}: no tip calibration or controller state within 90 s")
        t0 = time.monotonic()
        end = t0 + run_s
        kills = 0
        kinds: list[str] = []
        for goal in goals:
            if time.monotonic() > end - 20.0:
                break
            res.goals += 1
            outcome, faults_here = _one_goal(mon, goal, rng, kinds, res, lambda: kills, graph, garbage,
                                             overlay_file, end, fault_kinds, launcher.pid)
            kills += sum(1 for f in faults_here if f.label.startswith("kill_"))
            if outcome == "cut":
                res.goals -= 1
            elif outcome == "failed_with_reason":
                res.goals_failed_with_reason += 1
            elif outcome.startswith("reached"):
                res.goals_reached += 1
            for f in faults_here:
                f.outcome = outcome
                res.faults.append(vars(f))
        res.sim_s = time.monotonic() - t0     # from the graph being up: the simulated time judged
        mon.spin(1.0)
        dead = [n for n in GRAPH_NODES + (("tendon_driver",) if hil else ()) if not _node_pids(n, str(overlay_file))]
        if hil and not _children(launcher.pid, b"origami_arm_vs.driver.emulator"):
            dead.append(soak.BOARD_CHILD)
        if launcher.poll() is not None:
            dead.append("launcher")
        res.invariants = _invariants(mon, v_max, max_age, lo, hi, res, dead)
        if dead:
            res.notes.append(f"graph {graph}: left dead at the end: {', '.join(dead)}")
    finally:
        garbage.stdin.close()
        garbage.wait(10)
        mon.close()
        if launcher.poll() is None:
            os.kill(launcher.pid, signal.SIGINT)
            try:
                launcher.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(launcher.pid, signal.SIGKILL)
        log.close()
        shutil.rmtree(work, ignore_errors=True)
    return vars(res)


def _invariants(mon: Monitor, v_max: float, max_age: float, lo: float, hi: float, res: soak.GraphResult,
                dead: list) -> dict:
    from origami_arm_vs.sim import faults

    hidden = (faults.OCCLUDE_EE, faults.OCCLUDE_BASE, faults.FREEZE_CAMERA)
    windows = [(start, start + dur) for kind, start, dur in mon.fault_events if kind in hidden]
    # The servo always sends 2N values; the garbage sender's commands are 3 values long (and are
    # refused for their size): those are the garbage fault itself, not a command to judge.
    cmds = [c for _, c in mon.commands if len(c) != len(GARBAGE_COMMAND)]
    return {"non_finite_command": soak.non_finite_commands(cmds),
            "command_over_v_max": soak.commands_over(cmds, v_max),
            "tendon_length_outside_limits": soak.lengths_outside(mon.states, lo, hi),
            "command_on_stale_data": soak.commands_on_stale_data(mon.controller, max_age),
            "fault_not_on_diagnostics_within_1s": sum(1 for f in res.faults if f["shown_after_s"] is None),
            "jacobian_update_from_occluded_frame": soak.jacobian_updates_in(mon.controller, windows),
            "node_left_dead": len(dead)}


def _reached(mon: Monitor, since: float) -> bool:
    """The servo has held the goal, tip within tolerance, for HOLD_S up to now (samples after ``since``)."""
    recent = [c for c in mon.controller if c["wall"] >= max(since, time.monotonic() - HOLD_S)]
    span = recent[-1]["wall"] - recent[0]["wall"] if len(recent) > 1 else 0.0
    return (mon.phase == PHASE_HOLDING and span >= 0.8 * HOLD_S
            and all(c["status"] == STATUS_HOLD and c["tip_valid"] and c["tip_error_px"] <= TIP_TOL_PX
                    and c["tip_error_deg"] <= TIP_TOL_DEG for c in recent))


def _idle_since(mon: Monitor, t_goal: float) -> float | None:
    """Since when the reference generator has been idle with this goal in progress (a respawned
    generator has no goal: a user sees the arm stop and clicks again), or None."""
    if mon.phase != 0 or mon.idle_at is None or mon.idle_at < t_goal + 5.0:
        return None
    return mon.idle_at


def _send_goal(mon: Monitor, goal) -> tuple[bool, int] | None:
    """Send ``goal`` until goal_status answers it (≤ 10 s): (accepted, reason), or None."""
    n0 = len(mon.goal_status)
    for _ in range(20):
        mon.goal(goal)
        mon.spin(0.5)
        for _, acc, reason, u, v in mon.goal_status[n0:]:
            if abs(u - goal.u) < 1e-6 and abs(v - goal.v) < 1e-6:
                return acc, reason
    return None


def _one_goal(mon, goal, rng, kinds, res, kills_so_far, graph, garbage, overlay_file, end, fault_kinds, launcher_pid):
    answer = _send_goal(mon, goal)
    if answer is None:
        res.notes.append(f"graph {graph}: goal ({goal.u:.0f}, {goal.v:.0f}) px got no goal_status in 10 s")
        if not any("unanswered: reference_generator" in n for n in res.notes):
            res.notes.append(f"graph {graph}: unanswered: reference_generator " + _process_evidence(
                _node_pids("reference_generator", str(overlay_file))))
        return "not_recovered", []
    if not answer[0]:
        return "failed_with_reason", []
    t_goal = time.monotonic()
    times = [t_goal + t + float(rng.uniform(-2.0, 2.0)) for t in FAULT_TIMES_S]
    injected: list[soak.FaultOutcome] = []
    last_fault, resent = t_goal, False
    kills = kills_so_far()
    while time.monotonic() < end + END_GRACE_S:
        mon.spin(0.1)
        now = time.monotonic()
        if times and now >= times[0] and mon.phase != PHASE_HOLDING and now < end - LAST_FAULT_BEFORE_END_S:
            times.pop(0)
            if not kinds:
                kinds.extend(rng.permutation(fault_kinds))
            kind = kinds.pop()
            f = soak.make_fault(kind, rng, kills)
            kills += f.kind == "kill_node"
            n_diag = len(mon.diags)
            t_inject = _inject(mon, f, overlay_file, garbage, launcher_pid)
            mon.spin(soak.SHOWN_WITHIN_S + 0.2)
            # Judged by the status's own stamp (when the node said it). On the loaded machine this
            # monitor falls behind (seen: statuses processed 6 s after their stamp), so it judges
            # once it has caught up (soak.window_closed).
            watching = soak.SHOWN_BY[f.label]
            shown = soak.shown_on_diagnostics(t_inject, watching, mon.diags[n_diag:])
            for _ in range(100):                       # at most 10 s
                if shown is not None or soak.window_closed(t_inject, watching, mon.diags[n_diag:]):
                    break
                mon.spin(0.1)
                shown = soak.shown_on_diagnostics(t_inject, watching, mon.diags[n_diag:])
            if shown is None:   # what the watching nodes did say, for the report
                said = soak.statuses_after(t_inject, watching, mon.diags[n_diag:])
                res.notes.append(f"graph {graph}: {f.label} not on /diagnostics within {soak.SHOWN_WITHIN_S:g} s; "
                                 f"their statuses after it: {', '.join(said) or 'none'}")
            injected.append(soak.FaultOutcome(f.label, shown))
            last_fault = time.monotonic()
            continue
        if _reached(mon, last_fault):
            return ("reached_after_resend" if resent else "reached"), injected
        if mon.goal_status and mon.goal_status[-1][0] > t_goal and not mon.goal_status[-1][1] \
                and abs(mon.goal_status[-1][3] - goal.u) < 1e-6:
            return "failed_with_reason", injected
        idle_since = _idle_since(mon, t_goal)
        lost = (idle_since is not None and now - idle_since > 3.0) or mon.asked_again_at > last_fault

        if not resent and (now - last_fault > RESEND_AFTER_S or lost):
            resent = True
            res.resends += 1
            res.notes.append(f"graph {graph}: goal ({goal.u:.0f}, {goal.v:.0f}) px re-sent {now - t_goal:.0f} s in, "
                             f"after {', '.join(f.label for f in injected) or 'no fault'}")
            answer = _send_goal(mon, goal)
            if answer is not None and not answer[0]:
                return "failed_with_reason", injected
            last_fault = time.monotonic()
        elif resent and now - last_fault > GIVE_UP_AFTER_S:
            break
    if not injected and time.monotonic() >= end:
        return "cut", injected          # the soak ended under an undisturbed goal: not counted
    res.notes.append(f"graph {graph}: goal ({goal.u:.0f}, {goal.v:.0f}) px not reached "
                     f"after {', '.join(f.label for f in injected) or 'no fault'}")
    return "not_recovered", injected


def _inject(mon: Monitor, f: soak.PlannedFault, overlay_file: Path, garbage: subprocess.Popen,
            launcher_pid: int) -> float:
    """Inject ``f``; returns the system time (s, the clock of ROS stamps here) of the injection."""
    t = time.time()
    if f.kind in soak.CAMERA_FAULTS:
        mon.camera_fault(f)
    elif f.kind == "kill_node":
        for pid in _node_pids(f.node, str(overlay_file)):
            os.kill(pid, signal.SIGKILL)
    elif f.kind == "kill_board":      # the launcher respawns it; it finds its positions in its state file
        for pid in _children(launcher_pid, b"origami_arm_vs.driver.emulator"):
            os.kill(pid, signal.SIGKILL)
    elif f.kind == "garbage":
        garbage.stdin.write(f"{f.duration_s}\n")
        garbage.stdin.flush()
        garbage.stdout.readline()      # "go": the burst starts now
        t = time.time()
    return t


def garbage_sender(domain: int) -> int:
    """``--garbage-sender D``: one line on stdin (seconds) → "go" on stdout, then malformed
    messages on every input at 100 Hz for that long. A process of its own, so the monitor does not
    record the garbage it sends (a participant hears its own publications)."""
    mon = Monitor(domain, garbage=True)
    try:
        mon.spin(2.0)      # discovery
        for line in sys.stdin:
            print("go", flush=True)
            mon.garbage(float(line))
    finally:
        mon.close()
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Fault soak on the sim graph (doc/soak/report.md).")
    ap.add_argument("--out", default="doc/soak", help="folder for soak.json and report.md")
    ap.add_argument("--graphs", type=int, default=4, help="sim graphs side by side (default 4)")
    ap.add_argument("--minutes", type=float, default=9.0, help="wall minutes each graph runs goals (default 9)")
    ap.add_argument("--hil-graphs", type=int, default=1,
                    help="how many of the graphs (the last ones) run the hil profile: tendon_driver, a pty and the "
                         "board emulator, which is also killed and restarted (default 1)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--first-domain", type=int, default=150, help="ROS_DOMAIN_ID of graph 0; the next ones follow")
    ap.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--garbage-sender", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.garbage_sender is not None:
        return garbage_sender(args.garbage_sender)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.worker is not None:
        profile = "hil" if args.worker >= args.graphs - args.hil_graphs else "sim"
        r = run_graph(args.worker, args.first_domain + args.worker, args.minutes * 60.0, args.seed + args.worker, out,
                      profile)
        (out / f"graph{args.worker}.json").write_text(json.dumps(r, indent=1))
        return 0
    t0 = time.monotonic()
    workers = [subprocess.Popen([sys.executable, "-m", "origami_arm_vs.evaluation.soak_run", "--out", str(out),
                                 "--minutes", str(args.minutes), "--seed", str(args.seed),
                                 "--first-domain", str(args.first_domain), "--graphs", str(args.graphs),
                                 "--hil-graphs", str(args.hil_graphs), "--worker", str(g)])
               for g in range(args.graphs)]
    codes = [w.wait() for w in workers]
    results = []
    for g, code in enumerate(codes):
        f = out / f"graph{g}.json"
        if code != 0 or not f.exists():
            print(f"soak: graph {g} worker failed (exit {code}); see {out}/graph{g}_launch.log", file=sys.stderr)
            return 1
        results.append(json.loads(f.read_text()))
        f.unlink()
    summary = soak.combine(results)
    wall = time.monotonic() - t0
    summary["wall_minutes"] = round(wall / 60.0, 2)
    (out / "soak.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "report.md").write_text(soak.report_markdown(summary, "make soak", wall))
    ok, why = soak.passed(summary)
    print(f"soak: {summary['faults']} faults, {summary['goals']} goals, {summary['recovered']} recovered, "
          f"{summary['sim_minutes']:.1f} sim min in {wall / 60.0:.1f} min; invariants {summary['invariants']}; "
          + ("PASSED" if ok else "NOT PASSED: " + "; ".join(why)))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
