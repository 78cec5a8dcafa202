"""reference_generator — goal → desired shape (image-space IK) → growing reference, module by module.

Subscribes
  ``goal_pose``         geometry_msgs/PoseStamped, reliable: goal end-effector pose in the image
                        (position.x, .y = pixel u, v; orientation = rotation about z by the tip
                        heading psi = atan2(dv, du)); see msg_defs/README.md, goal_pose.
  ``markers``           MarkerPoses, sensor-data: base pose and the plane's scale for the IK.
  ``features``          Features, sensor-data: the active module's measured [s, kappa].
  ``controller_state``  ControllerState, reliable: tendon-limit flags (re-plan on a stall).
  ``arcs``              ModuleArcs, sensor-data: the frozen modules' measured tip poses. When module
                        i > 1 starts growing, modules i.. are planned again from module i-1's
                        measured tip pose (doc/design.md §4); a goal that start cannot reach keeps
                        the plan it had.
  ``obstacles``         Obstacles, reliable + transient local: rectangles the IK keeps clear of
                        (used from the next goal or re-plan on).
  ``tendons/state``     sensor_msgs/JointState: tendon lengths (mm). A goal (or a reset) while the
                        arm is grown first shrinks it back, the last module first (phase
                        SHRINKING), until every channel is at the lower limit; without tendon
                        state a grown arm's new goal is refused (REASON_CANNOT_SHRINK).
Publishes
  ``reference``         Reference, reliable, every control period: f*, fdot*, active, phase.
  ``desired_shape``     DesiredShape, reliable + transient local: the accepted goal's shape.
  ``goal_status``       GoalStatus, reliable: accepted / rejected with a reason, per goal.
Services (std_srvs/Trigger)
  ``grow/start`` (start, or resume after a pause), ``grow/pause``, ``grow/reset``.
Parameters
  :data:`origami_arm_vs.control.sequencer.GENERATOR_PARAMETERS` (doc/parameters.md).
Frames
  image pixels (u right, v down); headings rad.
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from origami_arm_vs_msgs.msg import (ControllerState, DesiredShape, Features, GoalStatus, MarkerPoses, ModuleArcs,
                                     Obstacles, Reference)
from std_srvs.srv import Trigger

from origami_arm_vs.model.arc import Pose
from origami_arm_vs.errors import OrigamiArmError, UnreachableGoalError
from origami_arm_vs.model.obstacles import PolygonObstacle
from origami_arm_vs.model.planner import plan_shape
from origami_arm_vs.control.grow import StallRule
from origami_arm_vs.control.reference import ReferenceConfig
from origami_arm_vs.control.sequencer import GENERATOR_PARAMETERS, GrowSequencer, Phase, SequencerConfig
from origami_arm_vs.control.shrink import ShrinkRule
from origami_arm_vs.vision.shape import ShapeEstimator
from origami_arm_vs.model.tendon import TendonGeometry
from origami_arm_vs.parameters import from_parameters
from origami_arm_vs.nodes.common import (GraphNode,
                                         LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS, declare_parameters, decode_or_warn,
                                         encode, marker_frame_problem, mounts, now_s, obstacles, spin, tendon_lengths)

REASONS = {"too_far": "REASON_TOO_FAR", "too_close": "REASON_TOO_CLOSE", "bending_limit": "REASON_BENDING_LIMIT",
           "blocked_by_obstacle": "REASON_BLOCKED_BY_OBSTACLE", "invalid_goal": "REASON_INVALID_GOAL"}


def goal_from_pose_msg(msg: PoseStamped, width: float, height: float) -> Pose:
    """The image goal of a PoseStamped; raises UnreachableGoalError('invalid_goal') with the why."""
    p, q = msg.pose.position, msg.pose.orientation
    vals = (p.x, p.y, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(x) for x in vals):
        raise UnreachableGoalError("invalid_goal", f"goal has non-finite numbers: {vals}")
    if not (0.0 <= p.x < width and 0.0 <= p.y < height):
        raise UnreachableGoalError("invalid_goal", f"goal ({p.x:.1f}, {p.y:.1f}) px is outside the "
                                   f"{width:.0f}x{height:.0f} image")
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if norm < 1e-6 or math.hypot(q.x, q.y) > 1e-3 * norm:
        raise UnreachableGoalError("invalid_goal", "goal orientation must be a rotation about the image z axis "
                                   f"(got quaternion {q.x:.3f}, {q.y:.3f}, {q.z:.3f}, {q.w:.3f})")
    return Pose(float(p.x), float(p.y), 2.0 * math.atan2(q.z, q.w))


class ReferenceGeneratorNode(GraphNode):
    def __init__(self):
        super().__init__("reference_generator")
        prm = declare_parameters(self, GENERATOR_PARAMETERS)
        self.n = prm["n_modules"]
        rate = prm["control_rate_hz"]
        self.auto_start = prm["auto_start"]
        try:
            self.seq = GrowSequencer(from_parameters(SequencerConfig, prm,
                                                     reference=from_parameters(ReferenceConfig, prm)))
            self.geometry = from_parameters(TendonGeometry, prm)
            self.base_mount, self.ee_mount = mounts(prm)
            # Shrunk = every channel within shrink_tol_mm of the lower limit (the servo stops at it
            # plus its margin).
            self.shrink = from_parameters(ShrinkRule, prm, shrunk_mm=prm["tendon_min_mm"])
        except OrigamiArmError as exc:
            self.get_logger().fatal(f"bad reference_generator parameters: {exc}")
            raise SystemExit(2)
        self.margin = prm["ik_margin"]
        self.clearance = prm["clearance_px"]
        self.obstacles = obstacles(self, prm)
        self.width = prm["image_width_px"]
        self.height = prm["image_height_px"]
        self.stall_time = prm["stall_time_s"]
        self.replan_step = prm["replan_margin_step"]
        self.max_replans = prm["max_replans"]
        self.stall = StallRule(self.stall_time, self.replan_step, self.max_replans)
        self.estimator: ShapeEstimator | None = None
        self.base_view = None
        self.px_per_mm: list[float] = []
        self.base_scale: list[float] = []
        self.goal: Pose | None = None
        self.margins = [self.margin] * self.n
        self.replans = [0] * self.n
        self.pending_start = False
        self.last_s = 0.0
        self.fresh: list = []
        self.stalled_for = 0.0
        self.at_limit = False
        self.frame_id = ""  # the camera frame of the markers, for the headers of what this node publishes
        self.lengths = None          # newest tendon lengths (N, 2) mm and when they came (s)
        self.lengths_time = -math.inf
        self.state_timeout = prm["tendon_state_timeout_s"]
        self.dt = 1.0 / rate
        self.ref_pub = self.create_publisher(Reference, "reference", RELIABLE_QOS)
        self.shape_pub = self.create_publisher(DesiredShape, "desired_shape", LATCHED_QOS)
        self.status_pub = self.create_publisher(GoalStatus, "goal_status", RELIABLE_QOS)
        self.create_subscription(PoseStamped, "goal_pose", self.on_goal, RELIABLE_QOS)
        self.create_subscription(MarkerPoses, "markers", self.on_markers, SENSOR_QOS)
        self.create_subscription(Features, "features", self.on_features, SENSOR_QOS)
        self.frozen_tips: dict[int, Pose] = {}   # module i's base = module i-1's measured tip, from ``arcs``
        self.replanned_for = -1                  # the module whose start was re-planned from
        self.desired: tuple = ()                 # the desired arcs now (frozen modules' plan + the rest)
        self.create_subscription(ModuleArcs, "arcs", self.on_arcs, SENSOR_QOS)
        self.create_subscription(ControllerState, "controller_state", self.on_controller_state, RELIABLE_QOS)
        self.create_subscription(JointState, "tendons/state", self.on_tendons, RELIABLE_QOS)
        self.drawn_obstacles: tuple = ()  # from the obstacles topic (the click tool), beside the parameter's
        self.create_subscription(Obstacles, "obstacles", self.on_obstacles, LATCHED_QOS)
        self.create_service(Trigger, "grow/start", self.on_start)
        self.create_service(Trigger, "grow/pause", self.on_pause)
        self.create_service(Trigger, "grow/reset", self.on_reset)
        self.create_timer(self.dt, self.on_tick)

    # -- inputs ------------------------------------------------------------------------
    def on_markers(self, msg: MarkerPoses) -> None:
        m = decode_or_warn(self, "MarkerPoses", msg, "markers")
        if m is None:
            return
        self.frame_id = m["frame_id"]
        if not (m["base_detected"] and m["ee_detected"]):
            return
        problem = marker_frame_problem(m) or (None if m["base_px_per_mm"] > 0 else "base px/mm is not positive")
        if problem:
            self.get_logger().warn(f"ignored a frame: {problem}", throttle_duration_sec=2.0)
            return
        if self.estimator is None:
            self.estimator = ShapeEstimator(self.n, self.base_mount, self.ee_mount, m["marker_side_mm"])
        try:
            self.base_view, _ = self.estimator.observe(np.reshape(m["base_corners"], (4, 2)),
                                                       np.reshape(m["ee_corners"], (4, 2)))
        except OrigamiArmError as exc:
            self.get_logger().warn(f"ignored a frame: {exc}", throttle_duration_sec=2.0)
            return
        self.base_scale.append(m["base_px_per_mm"])
        self.base_scale = self.base_scale[-300:]

    def on_features(self, msg: Features) -> None:
        f = decode_or_warn(self, "Features", msg, "features")
        if f is None:
            return
        if not f["s"] > 0:
            self.get_logger().warn("ignored features with s <= 0", throttle_duration_sec=2.0)
            return
        self.fresh.append((int(f["active"]), f["s"], f["kappa"]))

    def on_arcs(self, msg: ModuleArcs) -> None:
        a = decode_or_warn(self, "ModuleArcs", msg, "arcs")
        if a is None:
            return
        active = int(a["active"])
        if 0 < active < len(a["base_u"]) and a["frozen"][active - 1]:
            tip = Pose(a["base_u"][active], a["base_v"][active], a["base_psi"][active])
            if all(math.isfinite(x) for x in (tip.u, tip.v, tip.psi)):
                self.frozen_tips[active] = tip

    def on_tendons(self, msg: JointState) -> None:
        lengths = tendon_lengths(self, msg, self.n)
        if lengths is not None:
            self.lengths, self.lengths_time = lengths, now_s(self)

    def _to_shrink(self) -> tuple[bool, int | None]:
        """(tendon state known?, the module to retract now or None when the arm is shrunk)."""
        if self.lengths is None or now_s(self) - self.lengths_time > self.state_timeout:
            return False, None
        return True, self.shrink.module_to_shrink(self.lengths)

    def on_controller_state(self, msg: ControllerState) -> None:
        c = decode_or_warn(self, "ControllerState", msg, "controller_state")
        if c is None:
            return
        self.at_limit = any(c["at_limit"])

    def on_obstacles(self, msg: Obstacles) -> None:
        o = decode_or_warn(self, "Obstacles", msg, "obstacles")
        if o is None:
            return
        try:
            rects = tuple(PolygonObstacle(((a, b), (c, b), (c, d), (a, d)))
                          for a, b, c, d in zip(o["u_min"], o["v_min"], o["u_max"], o["v_max"]))
        except OrigamiArmError as exc:
            self.get_logger().warn(f"ignored an obstacle set: {exc}")
            return
        self.drawn_obstacles = rects
        self.get_logger().info(f"{len(rects)} obstacle rectangle(s) for the next plan")

    def _status(self, accepted: bool, reason: str, goal) -> None:
        self.status_pub.publish(encode("GoalStatus", {
            "stamp": now_s(self), "frame_id": self.frame_id, "accepted": accepted,
            "reason": getattr(GoalStatus, reason),
            "goal_u": goal[0], "goal_v": goal[1], "goal_psi": goal[2]}))

    def _plan(self, goal: Pose, first: int = 0, start: Pose | None = None):
        start = start or self.estimator.base_pose(self.base_view)
        p_ref = self.base_view.pose_at((0.0, 0.0)).position
        # Shrunk modules sit on the straight line from the base only before anything has grown.
        shrunk = self.estimator.shrunk_lengths_px(self.base_view, self.geometry.length_min_mm) if first == 0 else None
        ik, scales = plan_shape(start, goal, self.geometry, self.margins[first:], self.estimator.plane, p_ref,
                                float(np.mean(self.base_scale)), obstacles=tuple(self.obstacles) + self.drawn_obstacles,
                                clearance_px=self.clearance, shrunk_px=shrunk)
        return ik, scales

    def on_goal(self, msg: PoseStamped) -> None:
        raw = (msg.pose.position.x, msg.pose.position.y, 0.0)
        try:
            goal = goal_from_pose_msg(msg, self.width, self.height)
            raw = (goal.u, goal.v, goal.psi)
            if self.base_view is None:
                self.get_logger().error("goal rejected: no frame with both markers yet")
                self._status(False, "REASON_NOT_CALIBRATED", raw)
                return
            known, grown = self._to_shrink()
            if not known and self.seq.phase != Phase.IDLE:
                self.get_logger().error("goal rejected: the arm may be grown and its tendon lengths are unknown "
                                        "(no tendons/state), so it cannot be shrunk back first; the previous goal "
                                        "stays")
                self._status(False, "REASON_CANNOT_SHRINK", raw)
                return
            self.margins = [self.margin] * self.n
            ik, scales = self._plan(goal)
        except UnreachableGoalError as exc:
            # Throttled: a flood of bad goals must not drown the log (goal_status answers each one).
            self.get_logger().error(f"goal rejected ({exc.reason}): {exc}; the previous goal stays",
                                    throttle_duration_sec=1.0)
            self._status(False, REASONS[exc.reason], tuple(x if math.isfinite(x) else 0.0 for x in raw))
            return
        except OrigamiArmError as exc:
            self.get_logger().error(f"goal rejected: {exc}; the previous goal stays", throttle_duration_sec=1.0)
            self._status(False, "REASON_INVALID_GOAL", tuple(x if math.isfinite(x) else 0.0 for x in raw))
            return
        self.goal, self.px_per_mm, self.replans = goal, scales, [0] * self.n
        self.frozen_tips, self.replanned_for, self.desired = {}, -1, ik.best.arcs
        self.seq.set_targets(ik.best.shapes)
        self._publish_shape(ik)
        self._status(True, "REASON_NONE", raw)
        self.get_logger().info("goal accepted: " + ", ".join(
            f"module {k + 1} s*={s:.1f} px kappa*={kk:.5f} /px" for k, (s, kk) in enumerate(ik.best.shapes)))
        if grown is not None:
            # Module 1's tip is seen through the tip offset only while the later modules are shrunk:
            # growing again from here would servo on a tip it cannot measure.
            self.seq.shrink(grown)
            self.get_logger().info(f"the arm is grown: shrinking it back first (module {grown + 1} first), "
                                   "then growing to the new goal")
        self.pending_start = bool(self.auto_start)

    def _publish_shape(self, ik) -> None:
        arcs = self.desired
        self.shape_pub.publish(encode("DesiredShape", {
            "stamp": now_s(self), "frame_id": self.frame_id, "n_modules": len(arcs), "goal_u": self.goal.u,
            "goal_v": self.goal.v,
            "goal_psi": self.goal.psi, "base_u": tuple(a.base.u for a in arcs), "base_v": tuple(a.base.v for a in arcs),
            "base_psi": tuple(a.base.psi for a in arcs), "s_star": tuple(a.s for a in arcs),
            "kappa_star": tuple(a.kappa for a in arcs), "px_per_mm": tuple(self.px_per_mm), "cost": ik.best.cost}))

    # -- services ------------------------------------------------------------------------
    def on_start(self, _req, res):
        if self.seq.ref is None:
            res.success, res.message = False, "no accepted goal yet: send one on goal_pose"
        elif self.seq.phase == Phase.PAUSED:
            self.seq.resume(now_s(self))
            res.success, res.message = True, "resumed"
        elif self.seq.phase == Phase.IDLE:
            self.pending_start = True
            res.success, res.message = True, "starting with the next features of module 1"
        else:
            res.success, res.message = False, f"already {self.seq.phase.name.lower()}"
        return res

    def on_pause(self, _req, res):
        ok = self.seq.phase in (Phase.GROWING, Phase.SETTLING)
        self.seq.pause(now_s(self))
        res.success, res.message = ok, "paused" if ok else f"nothing to pause ({self.seq.phase.name.lower()})"
        return res

    def on_reset(self, _req, res):
        self.seq.reset()
        self.pending_start = False
        known, grown = self._to_shrink()
        if grown is not None:
            self.seq.shrink(grown)
            res.success, res.message = True, (f"reset: shrinking the arm back (module {grown + 1} first); then "
                                              "module 1 next; call grow/start (or send a goal) to grow")
        else:
            res.success, res.message = True, "reset: module 1 next; call grow/start (or send a goal) to grow"
            if not known:
                res.message += " (tendon lengths unknown: the arm is taken to be shrunk)"
        return res

    # -- the control period ----------------------------------------------------------------
    def on_tick(self) -> None:
        t = now_s(self)
        if self.seq.phase == Phase.SHRINKING:
            self._shrink_step()
        fresh, self.fresh = self.fresh, []
        want = self.seq.active if self.seq.active >= 0 else 0
        mine = [x for x in fresh if x[0] == want]
        f = (float(np.mean([x[1] for x in mine])), float(np.mean([x[2] for x in mine]))) if mine else None
        if self.pending_start and self.seq.phase == Phase.IDLE and f is not None and want == 0:
            self.seq.start(t, f[0])
            self.pending_start = False
            self.get_logger().info(f"growing module 1 from s = {f[0]:.1f} px")
        if f is not None:
            self.last_s = f[0]
        state = self.seq.update(t, want if f is not None else None, f)
        if state.froze:
            self.get_logger().info(f"module {state.active} done; module {state.active + 1} next")
        self._switch_replan(t, state)
        self._stall_check(t, state)
        self.ref_pub.publish(encode("Reference", {
            "stamp": t, "frame_id": self.frame_id, "active": max(state.active, 0), "s_ref": float(state.f_ref[0]),
            "kappa_ref": float(state.f_ref[1]), "s_dot_ref": float(state.fdot_ref[0]),
            "kappa_dot_ref": float(state.fdot_ref[1]), "phase": int(state.phase),
            "n_modules": self.n}))

    def _shrink_step(self) -> None:
        """Move the shrinking on to the module before once one is shrunk; when all are, back to
        IDLE with the plan kept (and growth starts again if it is to). Stale tendon state: wait."""
        known, k = self._to_shrink()
        if not known:
            self.get_logger().warn("shrinking paused: no fresh tendon state", throttle_duration_sec=2.0)
            return
        if k is None:
            self.seq.reset()
            self.get_logger().info("the arm is shrunk: " + ("growing to the goal" if self.pending_start
                                                            else "call grow/start (or send a goal) to grow"))
        elif k != self.seq.active:
            self.seq.shrink(k)
            self.get_logger().info(f"module {k + 2} shrunk; shrinking module {k + 1}")

    def _switch_replan(self, t: float, state) -> None:
        """Module i > 0 has started growing: plan it (and the ones after it) from module i-1's measured
        tip. The tip heading of an image circle is not the body's under perspective, and module i's
        length multiplies that difference at the goal (issue 12)."""
        i = state.active
        if state.phase != Phase.GROWING or i <= 0 or self.replanned_for == i:
            return
        self.replanned_for = i
        start = self.frozen_tips.get(i)
        if start is None:
            self.get_logger().warn(f"module {i + 1} starts on the plan made from the base: module {i}'s measured "
                                   "tip pose has not arrived on arcs")
            return
        try:
            ik, scales = self._plan(self.goal, first=i, start=start)
        except UnreachableGoalError as exc:
            self.get_logger().info(f"module {i + 1} keeps its plan: from module {i}'s measured tip the goal is "
                                   f"out of its reach ({exc})")
            return
        self._apply_replan(t, i, ik, scales)
        s, k = ik.best.shapes[0]
        self.get_logger().info(f"module {i + 1} planned again from module {i}'s measured tip "
                               f"({start.u:.1f}, {start.v:.1f}) px: s*={s:.1f} px kappa*={k:.5f} /px")

    def _apply_replan(self, t: float, i: int, ik, scales) -> None:
        """Modules ``i..`` follow a new plan: their scales, the desired curve, the reference
        (restarted from the measured length) and the published shape."""
        self.px_per_mm[i:] = scales
        self.desired = tuple(self.desired[:i]) + ik.best.arcs
        self.seq.retarget(t, ik.best.shapes, self.last_s)
        self._publish_shape(ik)

    def _stall_check(self, t: float, state) -> None:
        self.stalled_for = self.stall.clock(self.stalled_for, state.phase, self.at_limit, self.dt)
        if not self.stall.expired(self.stalled_for):
            return
        self.stalled_for = 0.0
        i = state.active
        if not self.stall.may_replan(i, self.n, self.replans[i]):
            self.get_logger().error(self.stall.why_not(i, self.n), throttle_duration_sec=10.0)
            return
        self.replans[i] += 1
        self.margins[i] = self.stall.widened(self.margins[i])
        start = self.frozen_tips.get(i) if i > 0 else None
        if i > 0 and start is None:
            self.get_logger().error(f"module {i + 1} stalled and cannot be re-planned: module {i}'s measured tip "
                                    "pose has not arrived on arcs")
            return
        try:
            ik, scales = self._plan(self.goal, first=i, start=start)
        except UnreachableGoalError as exc:
            self.get_logger().error(f"module {i + 1} stalled and no re-plan reaches the goal: {exc}")
            return
        self._apply_replan(t, i, ik, scales)
        self.get_logger().warn(f"module {i + 1} stalled at a tendon limit: re-planned with margin "
                               f"{self.margins[i]:.2f}")


def main(args=None) -> int:
    return spin(ReferenceGeneratorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
