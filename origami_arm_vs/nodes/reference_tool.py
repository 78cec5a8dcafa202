"""reference_tool — the click-to-set goal tool: a web page on the annotated camera image.

Serves http://<address>:<http_port>/ (loopback by default; origami_arm_vs/webtool.py): the live
annotated image, click = goal position, drag = heading (origami_arm_vs/gesture.py), an IK
preview before the goal is committed with the reason when it is infeasible (computed here with the
reference generator's planner on the same markers, origami_arm_vs/preview.py), a tip-offset click
mode, optional rectangle obstacles for the preview IK, start/pause/reset/stop/resume buttons and
live plots of s and kappa against their references per module. The HTTP server runs in its own
threads; frames are handed over through a newest-wins slot, never queued.

Subscribes
  ``<image_topic>`` (camera/image_raw)  sensor_msgs/Image, sensor-data QoS (depth 1: newest wins).
  ``markers``, ``arcs``, ``features``   MarkerPoses, ModuleArcs, Features (sensor-data QoS).
  ``desired_shape``                     DesiredShape (reliable, transient local).
  ``reference``, ``controller_state``, ``goal_status``   Reference, ControllerState, GoalStatus (reliable).
  ``tip_offset_status``                 TipOffsetStatus (reliable, transient local): arc_fitter's answer
                                        to each tip click, paired with the click by its stamp.
  ``<annotated_topic>_mouse_left``      geometry_msgs/Point, reliable: rqt_image_view's clicks on the
                                        annotated image (x, y = source px): 1st = position, 2nd = heading.
Publishes
  ``<annotated_topic>`` (camera/image_annotated)  sensor_msgs/Image bgr8, sensor-data QoS, one per
                                        camera frame, only while someone subscribes (the overlay is
                                        not drawn at all while neither it nor a page is watched).
  ``goal_pose``                         geometry_msgs/PoseStamped, reliable (msg_defs/README.md, goal_pose).
  ``tip_click``                         geometry_msgs/PointStamped, reliable: a module's tip (px),
                                        module 1's, then 2's, ... N-1's (arc_fitter's order),
                                        each click with a stamp of its own, re-sent every
                                        ``tip_click_resend_s`` (at most ``tip_click_resends`` times)
                                        until arc_fitter answers it (origami_arm_vs/tool/tip_ack.py).
  ``obstacles``                         Obstacles, reliable + transient local: the page's rectangles,
                                        for the reference generator's IK.
Service clients (std_srvs/Trigger)
  ``grow/start``, ``grow/pause``, ``grow/reset`` (reference_generator); ``stop``, ``resume``
  (servo_controller) — the page's STOP calls ``stop`` directly.
Parameters
  :data:`origami_arm_vs.tool.server.TOOL_PARAMETERS` (doc/parameters.md); the IK ones are the
  reference generator's own.
Frames
  image pixels of the camera frame (u right, v down); goal headings psi = atan2(dv, du), rad.
"""

from __future__ import annotations

import errno
import math
import threading
import time
from collections import deque

import numpy as np
from geometry_msgs.msg import Point, PointStamped, PoseStamped
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from origami_arm_vs_msgs.msg import (ControllerState, DesiredShape, Features, GoalStatus, MarkerPoses, ModuleArcs,
                                     Obstacles,
                                     Reference, TipOffsetStatus)
from std_srvs.srv import Trigger

from origami_arm_vs.tool.annotate import Overlay, draw
from origami_arm_vs.model.arc import Pose
from origami_arm_vs.messages import constants
from origami_arm_vs.errors import InvalidInputError, OrigamiArmError, UnreachableGoalError
from origami_arm_vs.tool.gesture import ClickPair, ImageView, check_inside, finite, goal_from_drag, yaw_quaternion
from origami_arm_vs.vision.image import ImageFields, from_array, to_array, to_bgr
from origami_arm_vs.tool.preview import GoalPreview, rectangle
from origami_arm_vs.tool.tip_ack import PendingTipClick, TipAnswer
from origami_arm_vs.model.tendon import TendonGeometry
from origami_arm_vs.tool.server import TOOL_PARAMETERS, App, FrameSlot, ToolServer, allowed_host_set
from origami_arm_vs.parameters import from_parameters
from origami_arm_vs.nodes.common import (GraphNode,
                                         LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS, declare_parameters, mounts, obstacles,
                     decode_or_warn,
                     encode, image_msg, now_s,
                     s_to_stamp, spin, stamp_to_s)

IMAGE_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=1)
SERVICES = {"start": "grow/start", "pause": "grow/pause", "reset": "grow/reset", "stop": "stop", "resume": "resume"}
#: Without camera images for this long, the overlay is drawn on a blank canvas (markers-only graphs).
NO_IMAGE_S = 1.0
MAX_OBSTACLES = 8
#: No page has asked for a frame for this long and nobody subscribes the annotated topic: skip drawing.
IDLE_S = 5.0


class ReferenceToolNode(GraphNode):
    def __init__(self):
        super().__init__("reference_tool")
        prm = declare_parameters(self, TOOL_PARAMETERS)
        address = prm["address"]
        port = prm["http_port"]
        extra = [h.strip() for h in prm["allowed_hosts"].split(",")]
        image_topic = prm["image_topic"]
        annotated = prm["annotated_topic"]
        quality = prm["jpeg_quality"]
        self.size = (prm["image_width_px"], prm["image_height_px"])
        self.service_timeout = prm["service_timeout_s"]
        self.plot_window = prm["plot_window_s"]
        self.tip_resend_s = prm["tip_click_resend_s"]
        self.tip_resends = prm["tip_click_resends"]
        n = prm["n_modules"]
        self.n_modules = n   # what the page says to click next after a tip click
        try:
            geometry = from_parameters(TendonGeometry, prm)
            base_mount, ee_mount = mounts(prm)
        except OrigamiArmError as exc:
            self.get_logger().fatal(f"bad reference_tool parameters: {exc}")
            raise SystemExit(2)
        self.param_obstacles = tuple(obstacles(self, prm))  # obstacle_circles_px, as the generator's
        self.preview = GoalPreview(n, base_mount, ee_mount, geometry, prm["ik_margin"], prm["clearance_px"])
        self.lock = threading.Lock()
        self.latest = {k: None for k in ("arcs", "desired", "reference", "markers", "state", "status")}
        self.preview_overlay = (None, None, True)  # arcs, goal (u, v, psi), feasible
        self.obstacles: list[tuple] = []
        self.clicks = ClickPair(*self.size)
        self.frame_id = ""
        self.last_image = -math.inf
        self.t0 = time.monotonic()
        self.features = deque()
        self.references = deque()
        self.goal_consts = constants(GoalStatus)
        self.reason_names = {v: k[len("REASON_"):].lower() for k, v in self.goal_consts.items()
                             if k.startswith("REASON_")}
        self.tip_reason_names = {v: k[len("REASON_"):].lower() for k, v in constants(TipOffsetStatus).items()
                                 if k.startswith("REASON_")}
        self.tip_pending: PendingTipClick | None = None
        self.tip_msg: PointStamped | None = None
        self.tip_last_ns = 0

        self.annot_pub = self.create_publisher(Image, annotated, SENSOR_QOS)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS)
        self.tip_pub = self.create_publisher(PointStamped, "tip_click", RELIABLE_QOS)
        self.obstacles_pub = self.create_publisher(Obstacles, "obstacles", LATCHED_QOS)
        self.clients_ = {k: self.create_client(Trigger, v) for k, v in SERVICES.items()}
        self.create_subscription(Image, image_topic, self.on_image, IMAGE_QOS)
        self.create_subscription(MarkerPoses, "markers", self.on_markers, SENSOR_QOS)
        self.create_subscription(ModuleArcs, "arcs", self._keep("arcs", "ModuleArcs"), SENSOR_QOS)
        self.create_subscription(DesiredShape, "desired_shape", self._keep("desired", "DesiredShape"), LATCHED_QOS)
        self.create_subscription(ControllerState, "controller_state", self._keep("state", "ControllerState"),
                                 RELIABLE_QOS)
        self.create_subscription(GoalStatus, "goal_status", self.on_goal_status, RELIABLE_QOS)
        self.create_subscription(Reference, "reference", self.on_reference, RELIABLE_QOS)
        self.create_subscription(TipOffsetStatus, "tip_offset_status", self.on_tip_status, LATCHED_QOS)
        self.create_subscription(Features, "features", self.on_features, SENSOR_QOS)
        self.create_subscription(Point, f"{annotated}_mouse_left", self.on_rqt_click, RELIABLE_QOS)
        self.create_timer(0.1, self.on_no_image_tick)
        # Runs only while a tip click waits for its answer (act_tip resets it, the tick cancels it).
        self.tip_timer = self.create_timer(min(0.1, self.tip_resend_s / 2), self.on_tip_resend_tick)
        self.tip_timer.cancel()

        self.frames = FrameSlot(quality)
        actions = {"preview": self.act_preview, "goal": self.act_goal, "tip": self.act_tip,
                   "service": self.act_service, "obstacles": self.act_obstacles}
        app = App(self.frames, self.state_json, actions, frozenset())
        try:
            self.server = ToolServer(app, address, port)
        except OSError as exc:
            if port == 0 or exc.errno != errno.EADDRINUSE:
                self.get_logger().fatal(f"cannot serve the page on {address}:{port}: {exc} (set address/port)")
                raise SystemExit(2)
            # A second launch on the same machine: serve anyway, on a free port (logged below).
            self.get_logger().error(f"port {port} is in use (another reference_tool?); using a free port")
            self.server = ToolServer(app, address, 0)
        app.allowed_hosts = allowed_host_set(self.server.port, address, extra)
        self.server.start()
        self.url = self.server.url(address)
        self.get_logger().info(f"reference tool at {self.url} (click = goal position, drag = heading)")

    # -- ROS inputs ----------------------------------------------------------------------------
    def _keep(self, key: str, msg_name: str):
        def cb(msg):
            d = decode_or_warn(self, msg_name, msg)
            if d is not None:
                with self.lock:
                    self.latest[key] = d
        return cb

    def on_markers(self, msg) -> None:
        m = decode_or_warn(self, "MarkerPoses", msg, "markers")
        if m is None:
            return
        with self.lock:
            self.latest["markers"] = m
        self.preview.observe(m)

    def on_reference(self, msg) -> None:
        r = decode_or_warn(self, "Reference", msg)
        if r is None:
            return
        with self.lock:
            self.latest["reference"] = r
            self._append(self.references, (self._t(), int(r["active"]), r["s_ref"], r["kappa_ref"], int(r["phase"])))

    def on_features(self, msg) -> None:
        f = decode_or_warn(self, "Features", msg)
        if f is None:
            return
        with self.lock:
            self._append(self.features, (self._t(), int(f["active"]), f["s"], f["kappa"]))

    def on_goal_status(self, msg) -> None:
        st = decode_or_warn(self, "GoalStatus", msg)
        if st is None:
            return
        with self.lock:
            self.latest["status"] = st
        if not st["accepted"]:
            self.get_logger().warn(f"goal rejected by reference_generator: {self.reason_names.get(st['reason'])}")

    def on_tip_status(self, msg) -> None:
        st = decode_or_warn(self, "TipOffsetStatus", msg)
        if st is None:
            return
        answer = TipAnswer(bool(st["accepted"]), self.tip_reason_names.get(st["reason"], "unknown"),
                           int(st["module"]), (st["offset_x_mm"], st["offset_y_mm"]), bool(st["saved"]))
        with self.lock:
            pending = self.tip_pending
        # The exact stamp pairs answer and click (the decoded float seconds would not be exact).
        if pending is not None and pending.answer((msg.click_stamp.sec, msg.click_stamp.nanosec), answer):
            self.get_logger().info(f"arc_fitter answered the tip click after {pending.sends} send(s): "
                                   f"{pending.message()}")

    def on_tip_resend_tick(self) -> None:
        """Publish the pending tip click again when its re-send is due (never waits)."""
        with self.lock:  # with act_tip's reset under the same lock: a new click's timer is never cancelled
            pending, msg = self.tip_pending, self.tip_msg
            if pending is None or pending.settled:
                self.tip_timer.cancel()
                return
        if pending.due(time.monotonic()):
            self.tip_pub.publish(msg)
        elif pending.settled and pending.answer_ is None and not pending.superseded:
            self.get_logger().warn(f"no answer from arc_fitter to the tip click after {pending.sends} send(s)")

    def _t(self) -> float:
        return time.monotonic() - self.t0

    def _append(self, dq: deque, item) -> None:
        dq.append(item)
        while dq and item[0] - dq[0][0] > self.plot_window:
            dq.popleft()

    def _overlay(self) -> Overlay:
        with self.lock:
            arcs, goal, ok = self.preview_overlay
            return Overlay(arcs=self.latest["arcs"], desired=self.latest["desired"], reference=self.latest["reference"],
                           markers=self.latest["markers"], state=self.latest["state"], preview=arcs,
                           preview_goal=goal, preview_ok=ok, obstacles=tuple(self.obstacles),
                           pending_click=self.clicks.first)

    def on_image(self, msg: Image) -> None:
        try:
            bgr = to_bgr(to_array(ImageFields(msg.height, msg.width, msg.encoding, msg.is_bigendian, msg.step,
                                              msg.data)),
                         msg.encoding)
        except OrigamiArmError as exc:
            self.get_logger().warn(f"ignored an image: {exc}", throttle_duration_sec=2.0)
            return
        self.size = (float(msg.width), float(msg.height))
        self.clicks.width, self.clicks.height = self.size
        self.frame_id = msg.header.frame_id
        self.last_image = time.monotonic()
        self._show(bgr, stamp_to_s(msg.header.stamp), msg.header)

    def on_no_image_tick(self) -> None:
        """Markers but no camera images (the simulator's markers-only mode, a remote tracker): draw
        the overlay on a blank canvas so the tool still works."""
        if time.monotonic() - self.last_image < NO_IMAGE_S or self.latest["markers"] is None:
            return
        w, h = (int(x) for x in self.size)
        canvas = np.full((h, w, 3), 40, np.uint8)
        self._show(canvas, now_s(self), None)

    def _show(self, bgr, stamp: float, header) -> None:
        listeners = self.annot_pub.get_subscription_count()
        if not listeners and self.frames.idle_s() > IDLE_S:
            self.frames.put(bgr, stamp)  # nobody looks: keep the frame, spare the CPU the drawing
            return
        out = draw(bgr, self._overlay())
        self.frames.put(out, stamp)
        if listeners:
            self.annot_pub.publish(image_msg(from_array(out, "bgr8"), stamp, header=header))

    def on_rqt_click(self, msg: Point) -> None:
        try:
            goal = self.clicks.click(msg.x, msg.y)
            if goal is None:
                self.get_logger().info(f"rqt click at ({msg.x:.1f}, {msg.y:.1f}) px: goal position; "
                                       "click again for the heading")
                return
            self._commit(*goal)
        except OrigamiArmError as exc:
            self.get_logger().error(f"rqt click ignored: {exc}")

    # -- page actions (HTTP threads) --------------------------------------------------------------
    def _view(self, body: dict) -> ImageView:
        return ImageView(self.size[0], self.size[1], body.get("w"), body.get("h"))

    def _plan(self, u: float, v: float, psi: float):
        with self.lock:
            obstacles = list(self.param_obstacles) + [rectangle(*r) for r in self.obstacles]
        return self.preview.plan(Pose(u, v, psi), obstacles)

    def act_preview(self, body: dict) -> dict:
        if body.get("op") == "clear":
            with self.lock:
                self.preview_overlay = (None, None, True)
            return {"cleared": True}
        u, v, psi = goal_from_drag(self._view(body), body.get("x0"), body.get("y0"), body.get("x1"), body.get("y1"))
        goal = {"u": u, "v": v, "psi": psi, "psi_deg": math.degrees(psi)}
        try:
            ik = self._plan(u, v, psi)
        except UnreachableGoalError as exc:
            with self.lock:
                self.preview_overlay = (None, (u, v, psi), False)
            return {"feasible": False, "reason": exc.reason, "message": str(exc), "goal": goal}
        with self.lock:
            self.preview_overlay = (ik.best.arcs, (u, v, psi), True)
        return {"feasible": True, "goal": goal, "modules": [{"s": s, "kappa": k} for s, k in ik.best.shapes]}

    def _commit(self, u, v, psi) -> dict:
        u, v = check_inside(u, v, self.size[0], self.size[1], "goal")
        psi = finite("heading", psi)
        self._plan(u, v, psi)  # raises UnreachableGoalError: nothing is published
        msg = PoseStamped()
        s_to_stamp(now_s(self), msg.header.stamp)
        msg.header.frame_id = self.frame_id
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = float(u), float(v), 0.0
        q = msg.pose.orientation
        q.x, q.y, q.z, q.w = yaw_quaternion(psi)
        self.goal_pub.publish(msg)
        with self.lock:
            self.preview_overlay = (None, None, True)
        self.get_logger().info(f"goal published: ({u:.1f}, {v:.1f}) px, heading {math.degrees(psi):.1f} deg")
        return {"u": u, "v": v, "psi": psi, "psi_deg": math.degrees(psi)}

    def act_goal(self, body: dict) -> dict:
        return self._commit(body.get("u"), body.get("v"), body.get("psi"))

    def act_tip(self, body: dict) -> dict:
        """Publish a tip click and wait (this HTTP thread only) until arc_fitter answers it or the
        re-sends run out (on_tip_resend_tick); the answer in words for the page."""
        u, v = self._view(body).to_image(body.get("x"), body.get("y"), "tip click")
        msg = PointStamped()
        with self.lock:
            # A stamp of its own: the answer echoes it, and arc_fitter takes a repeat for a re-send.
            ns = max(self.get_clock().now().nanoseconds, self.tip_last_ns + 1)
            self.tip_last_ns = ns
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            msg.header.frame_id = self.frame_id
            msg.point.x, msg.point.y = float(u), float(v)
            pending = PendingTipClick((msg.header.stamp.sec, msg.header.stamp.nanosec), time.monotonic(),
                                      self.tip_resend_s, self.tip_resends, self.n_modules)
            if self.tip_pending is not None:
                self.tip_pending.supersede()
            self.tip_pending, self.tip_msg = pending, msg
            self.tip_timer.reset()
        self.tip_pub.publish(msg)
        self.get_logger().info(f"tip click published at ({u:.1f}, {v:.1f}) px")
        if not pending.wait(pending.wait_bound_s):
            pending.expire()  # the timer is late (a loaded machine): stop re-sending, say so
        a = pending.answer_
        return {"u": u, "v": v, "answered": a is not None, "accepted": bool(a and a.accepted),
                "reason": None if a is None else a.reason, "offset_mm": None if a is None else list(a.offset_mm),
                "saved": bool(a and a.saved), "sends": pending.sends, "message": pending.message(),
                "module": None if a is None else a.module, "tips": self.n_modules - 1, "all_set": pending.all_set}

    def act_service(self, body: dict) -> dict:
        name = body.get("name")
        if name not in SERVICES:
            raise InvalidInputError(f"unknown service {name!r}; one of {', '.join(SERVICES)}")
        client = self.clients_[name]
        if not client.service_is_ready():
            raise OrigamiArmError(f"service {SERVICES[name]} is not available (is its node running?)")
        done = threading.Event()
        fut = client.call_async(Trigger.Request())
        fut.add_done_callback(lambda _f: done.set())
        if not done.wait(self.service_timeout):
            raise OrigamiArmError(f"service {SERVICES[name]} did not answer within {self.service_timeout:g} s")
        res = fut.result()
        return {"success": bool(res.success), "message": res.message}

    def act_obstacles(self, body: dict) -> dict:
        op = body.get("op")
        with self.lock:
            if op == "clear":
                self.obstacles = []
            elif op == "add":
                view = self._view(body)
                u0, v0 = view.to_image(body.get("x0"), body.get("y0"), "obstacle corner")
                u1, v1 = view.to_image(body.get("x1"), body.get("y1"), "obstacle corner")
                rectangle(u0, v0, u1, v1)  # raises on a rectangle without area
                if len(self.obstacles) >= MAX_OBSTACLES:
                    raise InvalidInputError(f"at most {MAX_OBSTACLES} obstacles")
                self.obstacles.append((u0, v0, u1, v1))
            else:
                raise InvalidInputError(f"obstacles op must be 'add' or 'clear', got {op!r}")
            rects = [(min(a, c), min(b, d), max(a, c), max(b, d)) for a, b, c, d in self.obstacles]
        self.obstacles_pub.publish(encode("Obstacles", {
            "stamp": now_s(self), "frame_id": self.frame_id, "n_obstacles": len(rects),
            "u_min": tuple(r[0] for r in rects), "v_min": tuple(r[1] for r in rects),
            "u_max": tuple(r[2] for r in rects), "v_max": tuple(r[3] for r in rects)}))
        return {"obstacles": rects}

    def state_json(self, since: float) -> dict:
        with self.lock:
            ref, st, status = self.latest["reference"], self.latest["state"], self.latest["status"]
            feats = [x for x in self.features if x[0] > since]
            refs = [x for x in self.references if x[0] > since]
        until = max([since] + [x[0] for x in feats[-1:] + refs[-1:]])
        verdict = None
        if status is not None:
            verdict = {"accepted": bool(status["accepted"]),
                       "reason": self.reason_names.get(status["reason"], "unknown"),
                       "goal": [status["goal_u"], status["goal_v"], status["goal_psi"]]}
        phases = ("idle", "growing", "settling", "switching", "holding", "paused", "shrinking back first")
        parts = []
        if ref is not None:
            parts.append(f"module {int(ref['active']) + 1}: "
                         f"{phases[ref['phase']] if ref['phase'] < len(phases) else ref['phase']}")
        if st is not None:
            if st["status"] == ControllerState.STATUS_ALIGNING:
                parts.append("aligning the tip")
            else:
                parts.append(f"e_s {st['error_s']:+.1f} px, e_k {st['error_kappa']:+.2e} /px")
            if st["tip_valid"]:   # what the user judges: the measured tip against the goal
                parts.append(f"tip {st['tip_error_px']:.1f} px, {st['tip_error_deg']:.1f}° from the goal")
        if verdict is not None:
            parts.append("last goal " + ("accepted" if verdict["accepted"] else f"rejected: {verdict['reason']}"))
        return {"summary": " | ".join(parts) or "waiting for the graph", "goal_status": verdict,
                "image_size": list(self.size), "preview_ready": self.preview.ready, "n_modules": self.n_modules,
                "plots": {"features": feats, "reference": refs, "until": until}}

    def destroy_node(self):
        if getattr(self, "server", None) is not None:
            self.server.stop()
        return super().destroy_node()


def main(args=None) -> int:
    # The single-threaded executor: under the events executor the page's live image froze a few
    # seconds into a goal (test_reference_tool_browser, 3 runs of 3; the cause is not found). The
    # tool is not on the control path, and a 1280x720 image callback dwarfs the executor's cost.
    return spin(ReferenceToolNode, args, executor_kind="single")


if __name__ == "__main__":
    raise SystemExit(main())
