"""Each node, fed malformed input, logs it, publishes nothing wrong and keeps running.

Every node runs alone as a real process (``python -m origami_arm_vs.nodes.<name> --ros-args
--params-file config/params.yaml``) in a private ROS domain on loopback; the test is a second
rclpy participant that sends, on each of the node's typed input topics (``origami_arm_vs_msgs``),
messages with NaN / infinity in a float field or inside an array, an unbounded array one element
short or long of its ``n_*`` count, an enum value that is none of the message's constants and a
stamp whose nanoseconds overflow — plus inputs that pass those checks but make no sense (marker quads of 1e50 px, a
1e-300 mm marker, a desired shape with a missing curvature, a reference curvature of 1e307 /px),
and for reference_generator goals outside the image, NaN goals, tilted orientations and goals
before any marker frame. For each node it checks that

* the process is still alive afterwards, then stops cleanly (exit 0) on SIGINT;
* its log says why it ignored the input ("ignored a ... message", "goal rejected", ...);
* what it published is right: the simulated arm does not move on a garbage command and its state
  stays finite, the servo commands only zeros and never NaN, the goal status of a bad goal is
  "rejected" with the right reason and no desired shape goes out, the arc fitter publishes no
  arcs/features from garbage — and still fits the arm from the good frames that follow.

No traceback may appear in any node's log.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest


from geometry_msgs.msg import PointStamped, PoseStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from origami_arm_vs_msgs.msg import ControllerState, DesiredShape, Features, GoalStatus, MarkerPoses, ModuleArcs, Reference  # noqa: E402,E501
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402

from origami_arm_vs.messages import constants  # noqa: E402
from origami_arm_vs.nodes.arm_simulator import marker_values  # noqa: E402
from origami_arm_vs.nodes.common import LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS, decode, encode  # noqa: E402
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "config" / "params.yaml"
from rosgraph import NodeProcess, Observer, claim_domain  # noqa: E402

pytestmark = pytest.mark.ros

#: This module's private ROS domain (rosgraph.claim_domain). The tests run one after the other and
#: each stops its node and probe before the next starts.
DOMAIN = claim_domain()
#: Gap between two bursts of garbage that the node logs from the same (2 s-throttled) call site.
THROTTLE_GAP_S = 2.3


# ---------------------------------------------------------------------------------------------
# Harness: the node under test as a process, the test's own rclpy participant
# ---------------------------------------------------------------------------------------------

@pytest.fixture
def run_node(tmp_path):
    """``run_node(name)`` starts node ``name`` and a probe in this module's domain; everything is
    stopped and shut down at the end, whatever happened."""
    started: list[tuple[NodeProcess, Observer]] = []

    def start(name: str):
        proc = NodeProcess(name, DOMAIN, tmp_path)
        try:
            probe = Observer(DOMAIN, "robustness_probe")
        except BaseException:
            proc.stop()
            raise
        started.append((proc, probe))
        return proc, probe

    try:
        yield start
    finally:
        for proc, probe in started:
            try:
                proc.stop()
            finally:
                probe.close()


def finish(proc: NodeProcess, *expected_log: str) -> str:
    """Assert the node survived and logged each expected line; stop it; it must exit 0."""
    assert proc.alive(), f"{proc.name} died (exit {proc.proc.returncode}):\n{proc.log()}"
    time.sleep(0.1)
    log = proc.log()
    missing = [s for s in expected_log if s not in log]
    assert not missing, f"{proc.name} did not log {missing}:\n{log}"
    assert "Traceback" not in log, f"{proc.name} logged a traceback:\n{log}"
    rc = proc.stop()
    assert rc == 0, f"{proc.name} exited {rc} on SIGINT:\n{proc.log()}"
    return log


# ---------------------------------------------------------------------------------------------
# Malformed messages
# ---------------------------------------------------------------------------------------------

def f64(dims=(), data=()) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=l, size=s, stride=st) for l, s, st in dims]
    msg.data = [float(x) for x in data]
    return msg


def malformed(name: str, valid: dict) -> list:
    """Variants of a valid ``name`` message that every node must refuse whole (each breaks one rule
    of :func:`origami_arm_vs.messages.check`): NaN, +inf and -inf in a float field; NaN inside a
    float array; an unbounded array one element short and one too long; each enum field one past
    its largest constant; a stamp with 1e9 ns. Fields are set on the typed message directly, as a
    careless sender would (rclpy checks nothing on assignment by default)."""
    types = type(encode(name, valid)).get_fields_and_field_types()
    out = []

    def variant(field, value=None, *, edit=None):
        m = encode(name, valid)
        if edit is not None:
            edit(m)
        else:
            setattr(m, field, value)
        out.append(m)

    floats = [f for f, t in types.items() if t == "double"]
    variant(floats[0], math.nan)
    variant(floats[-1], math.inf)
    variant(floats[0], -math.inf)
    arrays = [f for f, t in types.items() if t.startswith(("double[", "sequence<double"))]
    good = encode(name, valid)
    for f in arrays[:1]:
        variant(f, [math.nan] + list(getattr(good, f))[1:])
    seqs = [f for f, t in types.items() if t.startswith("sequence<")]
    for f in seqs[:1]:
        variant(f, list(getattr(good, f))[:-1])
        variant(f, list(getattr(good, f)) + list(getattr(good, f))[-1:])
    consts = constants(good)
    for f in types:
        allowed = [v for k, v in consts.items() if k.startswith(f.upper() + "_")]
        if allowed:
            variant(f, max(allowed) + 1)

    def bad_stamp(m):
        m.header.stamp.nanosec = 1_000_000_000
    variant("header", edit=bad_stamp)
    return out


def changed(msg, **fields):
    """``msg`` with ``fields`` set directly, past :func:`encode`'s checks (as a careless sender)."""
    for k, v in fields.items():
        setattr(msg, k, v)
    return msg


def features(t: float, active: int = 0, s: float = 100.0, kappa: float = 0.001) -> dict:
    return {"stamp": t, "active": active, "s": s, "kappa": kappa, "frames": 1,
            "ee_valid": False, "ee_u": 0.0, "ee_v": 0.0, "ee_psi": 0.0}


def reference(t: float, active: int = 0, phase: int = 1, s_ref: float = 100.0, kappa_ref: float = 0.001) -> dict:
    return {"stamp": t, "active": active, "s_ref": s_ref, "kappa_ref": kappa_ref, "s_dot_ref": 0.0,
            "kappa_dot_ref": 0.0, "phase": phase, "n_modules": 2}


def controller_state(t: float) -> dict:
    return {"stamp": t, "measurement_stamp": t, "active": 0, "error_s": 0.0, "error_kappa": 0.0,
            "jacobian": (1.0, 2.0, -0.001, 0.001), "saturated": (False, False), "at_limit": (False, False),
            "updated": False,
            "status": 0, "tip_valid": False, "tip_error_px": 0.0, "tip_error_deg": 0.0}


def desired_shape(t: float, **over) -> dict:
    vals = {"stamp": t, "n_modules": 2, "goal_u": 640.0, "goal_v": 200.0, "goal_psi": -1.5,
            "base_u": (640.0, 645.0), "base_v": (600.0, 450.0), "base_psi": (-1.57, -1.5),
            "s_star": (150.0, 150.0), "kappa_star": (0.001, 0.0), "px_per_mm": (0.9, 0.9), "cost": 0.1}
    vals.update(over)
    return vals


class SimFrames:
    """Valid MarkerPoses from the core simulator (a shrunk, resting arm), stamped in ROS time."""

    def __init__(self):
        self.sim = ArmSimulator(SimConfig(n_modules=2, pixel_noise_px=0.3, seed=3))
        self.sim.step(np.zeros(4), 3.0)
        self.frames = [f for f in self.sim.poll_frames() if f.base is not None and f.ee is not None]
        assert len(self.frames) >= 60
        self.side = self.sim.config.marker_side_mm
        self.i = 0

    def values(self, stamp: float) -> dict:
        f = self.frames[self.i % len(self.frames)]
        self.i += 1
        return marker_values(f, self.side, stamp)

    def msg(self, stamp: float) -> MarkerPoses:
        return encode("MarkerPoses", self.values(stamp))

    def tip_click(self) -> PointStamped:
        click = PointStamped()
        click.point.x, click.point.y = (float(x) for x in self.sim.shrunk_tip_click_px())
        return click


def nonsense_markers(frames: SimFrames, stamp: float) -> list[MarkerPoses]:
    """MarkerPoses that pass the message checks (finite, right lengths) but describe no possible image: a 1e-300 mm
    marker, quads 1e50 px across, a collapsed (zero-area) base, a mirrored end effector, a
    non-positive marker side. The tiny marker comes first, as the first frame a node sees."""
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    out = []

    def variant(**over):
        v = frames.values(stamp)
        v.update(over)
        out.append(encode("MarkerPoses", v))

    variant(marker_side_mm=1e-300)
    variant(base_corners=tuple((sq * 1e50).ravel()), ee_corners=tuple((sq * 1e50 + 1e50).ravel()))
    variant(ee_corners=tuple((sq * 1e200).ravel()))
    variant(base_corners=(0.0,) * 8)
    v = frames.values(stamp)
    variant(ee_corners=tuple(np.reshape(v["ee_corners"], (4, 2))[::-1].ravel()))
    variant(marker_side_mm=-30.0)
    variant(marker_side_mm=0.0)
    return out


# ---------------------------------------------------------------------------------------------
# The tests
# ---------------------------------------------------------------------------------------------

def test_arm_simulator_ignores_garbage_commands(run_node):
    proc, probe = run_node("arm_simulator")
    states = probe.record(JointState, "tendons/state", RELIABLE_QOS)
    truth = probe.record(ModuleArcs, "sim/ground_truth", RELIABLE_QOS)
    cmd = probe.publisher(Float64MultiArray, "tendons/command", RELIABLE_QOS)
    probe.wait_matched([cmd], proc)
    assert probe.spin_until(lambda: len(states) >= 3 and len(truth) >= 3, 10.0), "no tendons/state from arm_simulator"
    base_pos = np.array(states[-1].position)
    base_truth = decode("ModuleArcs", truth[-1])
    assert base_pos.shape == (4,) and np.all(np.isfinite(base_pos))

    # Every garbage command has large finite channels: had one been taken, the arm would move.
    fwd = [10.0, 10.0, 10.0, 10.0]
    garbage = [f64(), f64(data=fwd[:3]), f64(data=fwd + [10.0]), f64(data=[math.nan] + fwd[1:]),
               f64(data=fwd[:3] + [math.inf]), f64(data=[-math.inf] * 4),
               f64([("origami_arm_vs/Reference", 0, 0)], [math.nan, 10.0, 10.0, 10.0])]
    n_before = len(states)
    for _ in range(10):                                   # ~1.5 s of garbage at ~20 Hz per kind
        probe.send(cmd, garbage, pause_s=0.02)
    probe.spin_for(0.3)
    after = states[n_before:]
    assert len(after) >= 10, "arm_simulator stopped publishing tendons/state"
    for js in after:
        pos, vel = np.array(js.position), np.array(js.velocity)
        assert np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)), (js.position, js.velocity)
        np.testing.assert_allclose(pos, base_pos, atol=1e-9, err_msg="a garbage command moved the arm")
        np.testing.assert_allclose(vel, 0.0, atol=1e-9)
    gt = decode("ModuleArcs", truth[-1])                  # passes the checks: finite, right lengths
    np.testing.assert_allclose(gt["s"], base_truth["s"], atol=1e-9)
    np.testing.assert_allclose(gt["kappa"], base_truth["kappa"], atol=1e-12)

    # Finite but far beyond the actuators: saturates at their speed limit; the state stays finite.
    n_before = len(states)
    probe.send(cmd, [f64(data=[1e308, -1e308, 1e308, -1e308])] * 10, pause_s=0.05)
    probe.spin_for(0.2)
    vmax = 12.0  # actuator_vmax_mm_s in config/params.yaml
    for js in states[n_before:]:
        assert np.all(np.isfinite(js.position)) and np.all(np.isfinite(js.velocity))
        assert np.all(np.abs(js.velocity) <= vmax + 1e-9), js.velocity
    decode("ModuleArcs", truth[-1])
    finish(proc, "ignored a tendon command")


def test_arc_fitter_publishes_nothing_from_garbage_and_recovers(run_node):
    proc, probe = run_node("arc_fitter")
    feats = probe.record(Features, "features", SENSOR_QOS)
    arcs = probe.record(ModuleArcs, "arcs", SENSOR_QOS)
    markers = probe.publisher(MarkerPoses, "markers", SENSOR_QOS)
    click = probe.publisher(PointStamped, "tip_click", RELIABLE_QOS)
    ref = probe.publisher(Reference, "reference", RELIABLE_QOS)
    probe.wait_matched([markers, click, ref], proc)
    frames = SimFrames()
    t = probe.now()

    probe.send(click, [frames.tip_click()])                                   # before any marker
    probe.send(ref, malformed("Reference", reference(t, phase=0)))
    bad_stamp = 4242.0                                                        # marks garbage frames
    probe.send(markers, malformed("MarkerPoses", frames.values(bad_stamp)))
    probe.send(markers, nonsense_markers(frames, bad_stamp))
    probe.spin_for(0.5)
    assert proc.alive(), f"arc_fitter died on garbage:\n{proc.log()}"
    assert feats == [] and arcs == [], "arc_fitter published from garbage markers"

    # Good frames after the garbage: the fitter still works (nothing above poisoned it).
    good_stamps = set()

    def good(k):
        msgs = []
        for _ in range(k):
            s = probe.now()
            good_stamps.add(s)
            msgs.append(frames.msg(s))
        return msgs

    probe.send(markers, good(30), pause_s=0.02)
    nan_click = PointStamped()
    nan_click.point.x, nan_click.point.y = math.nan, 100.0
    probe.send(click, [nan_click], pause_s=0.2)
    probe.send(click, [frames.tip_click()], pause_s=0.3)
    assert probe.spin_until(lambda: not proc.alive() or "tip offset of module 1" in proc.log(), 5.0)
    for _ in range(5):
        probe.send(markers, good(10), pause_s=0.02)
        if feats and arcs:
            break
    probe.spin_for(0.3)
    assert proc.alive(), f"arc_fitter died:\n{proc.log()}"
    assert feats and arcs, f"arc_fitter fits no arc from good frames after garbage:\n{proc.log()}"

    # Garbage again, now that the estimator runs: still nothing from it, good frames still fitted.
    probe.send(markers, malformed("MarkerPoses", frames.values(bad_stamp)))
    probe.send(markers, nonsense_markers(frames, bad_stamp))
    n_feats = len(feats)
    probe.send(markers, good(20), pause_s=0.02)
    probe.spin_for(0.3)
    assert len(feats) > n_feats, f"arc_fitter stopped fitting after the second garbage burst:\n{proc.log()}"
    for msg in feats:
        f = decode("Features", msg)                       # passes the checks: finite, known enums
        assert f["stamp"] in good_stamps and f["s"] > 0 and f["active"] == 0, f
    for msg in arcs:
        a = decode("ModuleArcs", msg)
        assert a["stamp"] in good_stamps and a["n_modules"] == 1, a
    finish(proc, "tip click ignored", "tip click rejected", "ignored a markers message", "ignored a frame",
           "ignored a reference message")


def test_reference_generator_rejects_bad_goals_and_garbage(run_node):
    proc, probe = run_node("reference_generator")
    status = probe.record(GoalStatus, "goal_status", RELIABLE_QOS)
    shapes = probe.record(DesiredShape, "desired_shape", LATCHED_QOS)
    refs = probe.record(Reference, "reference", RELIABLE_QOS)
    goal = probe.publisher(PoseStamped, "goal_pose", RELIABLE_QOS)
    markers = probe.publisher(MarkerPoses, "markers", SENSOR_QOS)
    feats = probe.publisher(Features, "features", SENSOR_QOS)
    cstate = probe.publisher(ControllerState, "controller_state", RELIABLE_QOS)
    probe.wait_matched([goal, markers, feats, cstate], proc)
    assert probe.spin_until(lambda: len(refs) >= 2, 10.0), "no reference from reference_generator"
    reasons = constants(GoalStatus)
    invalid, uncalibrated = reasons["REASON_INVALID_GOAL"], reasons["REASON_NOT_CALIBRATED"]

    def pose(u, v, q=(0.0, 0.0, math.sin(-0.75), math.cos(-0.75))):
        m = PoseStamped()
        m.header.frame_id = "camera_color_optical_frame"
        m.pose.position.x, m.pose.position.y = float(u), float(v)
        m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = q
        return m

    # (goal, expected reason, expected goal_u in the status) — all before any marker frame.
    goals = [(pose(2000.0, 100.0), invalid, 2000.0),                       # right of the 1280 px image
             (pose(-5.0, 100.0), invalid, -5.0),                           # left of it
             (pose(640.0, 1e9), invalid, 640.0),                           # far below it
             (pose(math.nan, 100.0), invalid, 0.0),                        # NaN position
             (pose(640.0, math.inf), invalid, 640.0),                      # infinite position
             (pose(640.0, 200.0, (0.0, 0.0, math.nan, 1.0)), invalid, 640.0),   # NaN orientation
             (pose(640.0, 200.0, (0.7071, 0.0, 0.0, 0.7071)), invalid, 640.0),  # about the x axis
             (pose(640.0, 200.0, (0.0, 0.0, 0.0, 0.0)), invalid, 640.0),   # not a rotation
             (pose(640.0, 200.0), uncalibrated, 640.0)]                    # fine, but no marker yet
    probe.send(goal, [g for g, _, _ in goals])
    t = probe.now()
    frames = SimFrames()
    probe.send(markers, malformed("MarkerPoses", frames.values(t)))
    probe.send(markers, nonsense_markers(frames, t))
    probe.send(feats, malformed("Features", features(t)))
    probe.send(feats, [encode("Features", features(t, s=-1.0)), encode("Features", features(t, s=0.0))])
    probe.send(cstate, malformed("ControllerState", controller_state(t)))
    # The nonsense frames must not count as a marker frame: a good goal is still "not calibrated".
    goals.append((pose(600.0, 250.0), uncalibrated, 600.0))
    probe.send(goal, [goals[-1][0]])
    n_refs = len(refs)
    assert probe.spin_until(lambda: len(status) >= len(goals) or not proc.alive(), 5.0)
    probe.spin_for(0.5)
    assert proc.alive(), f"reference_generator died:\n{proc.log()}"

    got = [decode("GoalStatus", m) for m in status]
    assert len(got) == len(goals), got
    for st, (_, reason, u) in zip(got, goals):
        assert st["accepted"] == 0 and st["reason"] == reason, st
        assert st["goal_u"] == pytest.approx(u), st
    assert shapes == [], "reference_generator published a desired shape without an accepted goal"
    assert len(refs) > n_refs, "reference_generator stopped publishing its reference"
    for msg in refs:
        r = decode("Reference", msg)                      # passes the checks: finite, known enums
        assert r["phase"] == Reference.PHASE_IDLE and r["active"] == 0, r
    finish(proc, "goal rejected (invalid_goal)", "goal rejected: no frame with both markers yet",
           "ignored a markers message", "ignored a frame", "ignored a features message",
           "ignored features with s <= 0", "ignored a controller_state message")


def test_servo_controller_commands_only_zeros_on_garbage(run_node):
    proc, probe = run_node("servo_controller")
    cmds = probe.record(Float64MultiArray, "tendons/command", RELIABLE_QOS)
    cstates = probe.record(ControllerState, "controller_state", RELIABLE_QOS)
    feats = probe.publisher(Features, "features", SENSOR_QOS)
    ref = probe.publisher(Reference, "reference", RELIABLE_QOS)
    shape = probe.publisher(DesiredShape, "desired_shape", LATCHED_QOS)
    tendons = probe.publisher(JointState, "tendons/state", RELIABLE_QOS)
    probe.wait_matched([feats, ref, shape, tendons], proc)
    assert probe.spin_until(lambda: len(cmds) >= 2, 10.0), "no tendons/command from servo_controller"

    def joint_state(pos):
        js = JointState()
        js.name = [f"m{i}_{c}" for i in (1, 2) for c in ("tendon1", "tendons23")][:len(pos)]
        js.position = [float(x) for x in pos]
        return js

    # Each message type has its own 2 s-throttled warning; bursts are spaced anyway.
    t = probe.now()
    probe.send(tendons, [JointState(), joint_state([150.0, math.nan, 150.0, 150.0]), joint_state([150.0] * 3),
                         joint_state([150.0, math.inf, 150.0, 150.0])])
    probe.send(feats, malformed("Features", features(t)))
    probe.spin_for(THROTTLE_GAP_S)
    probe.send(ref, malformed("Reference", reference(t)))
    probe.spin_for(THROTTLE_GAP_S)
    probe.send(shape, malformed("DesiredShape", desired_shape(t)))
    # Shapes whose arrays disagree with n_modules (refused by the message checks) or whose
    # scales are not positive (refused by the servo itself).
    probe.send(shape, [changed(encode("DesiredShape", desired_shape(t)), s_star=[150.0]),
                       encode("DesiredShape", desired_shape(t, px_per_mm=(0.9, 0.0))),
                       changed(encode("DesiredShape", desired_shape(t)), kappa_star=[0.001]),
                       encode("DesiredShape", desired_shape(t, s_star=(150.0, -1.0)))], pause_s=0.1)
    probe.spin_for(0.5)
    assert proc.alive(), f"servo_controller died on garbage:\n{proc.log()}"

    def stream(seconds, active, shape_msg, ref_kw):
        """Good tendon state and fresh features at ~20 Hz, with the given shape and reference. The
        new reference goes first, so the shape never meets the previous phase's reference."""
        probe.send(ref, [encode("Reference", reference(probe.now(), active=active, **ref_kw))], pause_s=0.3)
        probe.send(shape, [shape_msg], pause_s=0.1)
        deadline = time.monotonic() + seconds
        for _ in range(1000):
            if time.monotonic() >= deadline or not proc.alive():
                return
            now = probe.now()
            tendons.publish(joint_state([150.0] * 4))
            feats.publish(encode("Features", features(now, active=active)))
            ref.publish(encode("Reference", reference(now, active=active, **ref_kw)))
            probe.spin_for(0.05)

    # A shape whose curvature list is one short, then a growing reference for module 2.
    stream(1.0, 1, changed(encode("DesiredShape", desired_shape(probe.now())), kappa_star=[0.001]), {"phase": 1})
    # A shape with a curvature of 1e308 /px: no initial Jacobian exists for it.
    stream(1.0, 0, encode("DesiredShape", desired_shape(probe.now(), kappa_star=(1e308, 1e308))), {"phase": 1})
    # A sound shape but a reference curvature of 1e307 /px (would give a NaN command).
    stream(1.2, 0, encode("DesiredShape", desired_shape(probe.now())), {"phase": 1, "kappa_ref": 1e307})
    probe.spin_for(0.3)
    assert proc.alive(), f"servo_controller died:\n{proc.log()}"

    assert len(cmds) >= 50, f"servo_controller published only {len(cmds)} commands"
    for m in cmds:
        v = np.array(m.data)
        assert v.shape == (4,) and np.all(np.isfinite(v)), m.data
        assert np.all(v == 0.0), f"non-zero command {m.data} from garbage input"
    consts = constants(ControllerState)
    # inactive: no usable shape; invalid: shape/reference refused; hold: a period without features
    allowed = {consts["STATUS_INACTIVE"], consts["STATUS_INVALID"], consts["STATUS_HOLD"]}
    seen = {decode("ControllerState", m)["status"] for m in cstates}  # passes the checks: finite, known enums
    assert seen <= allowed, seen
    assert consts["STATUS_INVALID"] in seen, "the nonsense shape/reference never reached the servo step"
    finish(proc, "ignored tendon state", "ignored a Features message", "ignored a Reference message",
           "ignored a DesiredShape message", "ignored a desired shape with inconsistent arrays",
           "cannot start servoing module", "command zeroed: invalid")


def test_servo_controller_ages_a_reference_by_its_stamp_not_its_arrival(run_node):
    """A reference that arrives now but was stamped 1 s ago (a backlog delivered late, a generator
    that died meanwhile) is no reference: commands zero and /diagnostics WARN "no reference"; the
    same stream stamped now is live. (The soak saw a loaded servo still OK 1.4 s after the kill.)"""
    from diagnostic_msgs.msg import DiagnosticArray

    proc, probe = run_node("servo_controller")
    cstates = probe.record(ControllerState, "controller_state", RELIABLE_QOS)
    diags = probe.record(DiagnosticArray, "/diagnostics", 10)
    feats = probe.publisher(Features, "features", SENSOR_QOS)
    ref = probe.publisher(Reference, "reference", RELIABLE_QOS)
    shape = probe.publisher(DesiredShape, "desired_shape", LATCHED_QOS)
    tendons = probe.publisher(JointState, "tendons/state", RELIABLE_QOS)
    probe.wait_matched([feats, ref, shape, tendons], proc)
    probe.send(shape, [encode("DesiredShape", desired_shape(probe.now()))], pause_s=0.2)

    def stream(seconds, ref_age_s):
        js = JointState()
        js.name = [f"m{i}_{c}" for i in (1, 2) for c in ("tendon1", "tendons23")]
        deadline = time.monotonic() + seconds
        for _ in range(1000):
            if time.monotonic() >= deadline or not proc.alive():
                return
            now = probe.now()
            js.position = [150.0] * 4
            tendons.publish(js)
            feats.publish(encode("Features", features(now)))
            ref.publish(encode("Reference", reference(now - ref_age_s)))
            probe.spin_for(0.05)

    def said(since):
        return [s.message for d in diags[since:] for s in d.status if s.name == "servo_controller: command"]

    n_diag, n_state = len(diags), len(cstates)
    stream(2.0, ref_age_s=1.0)
    old = said(n_diag)
    # From the first "no reference" on (before it: "inactive", no reference yet), nothing else.
    first = next((k for k, m in enumerate(old) if "no reference" in m), None)
    assert first is not None and all("no reference" in m for m in old[first:]), old
    no_ref = constants(ControllerState)["STATUS_STALE"]      # what "no_reference" is sent as
    late = [decode("ControllerState", m) for m in cstates[n_state:]][-5:]
    assert late and all(c["status"] == no_ref for c in late), late
    n_diag = len(diags)
    stream(2.0, ref_age_s=0.0)
    fresh = said(n_diag)
    assert fresh and "no reference" not in fresh[-1], fresh     # the last: a status sent on the old ones may lead
    finish(proc, "command zeroed: no reference")
