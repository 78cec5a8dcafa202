"""arm_simulator — stands in for camera + arm: the core simulator run against ROS time.

Subscribes
  ``tendons/command``  std_msgs/Float64MultiArray, reliable: 4 tendon-length velocities (mm/s),
                       [m1 tendon 1, m1 tendons 2+3, m2 tendon 1, m2 tendons 2+3]; + = lengthen.
Publishes
  ``markers``          MarkerPoses (origami_arm_vs_msgs), sensor-data QoS: each simulated camera frame's base
                       and end-effector marker corners and poses (px), stamped with its capture
                       time, delivered after the simulated latency; drops as configured.
  ``tendons/state``    sensor_msgs/JointState, reliable: tendon lengths (mm) and velocities (mm/s),
                       joint names ``m<i>_tendon1``, ``m<i>_tendons23``. With
                       ``tendon_source: state`` (hardware in the loop) it is *subscribed* instead:
                       the actuators are real or emulated (tendon_driver publishes their state),
                       the arm follows those lengths, and ``tendons/command`` is not used here.
  ``sim/ground_truth`` ModuleArcs (origami_arm_vs_msgs), reliable: the true image arcs of all modules (for
                       tests and plots only — nothing in the loop may use them).
  ``camera/image_raw`` sensor_msgs/Image bgr8, sensor-data QoS, instead of ``markers`` when
                       ``render_images`` is true: the rendered camera view (arm, base plate, ArUco
                       markers) for marker_tracker.
  ``camera/camera_info`` sensor_msgs/CameraInfo with each rendered image: the simulated camera's
                       exact intrinsics (plumb_bob), same stamp and frame.
  ``tip_click``        geometry_msgs/PointStamped, reliable: the simulated user's clicks on the
                       true tips of the shrunk arm (``auto_tip_click``): module 1's, then, once
                       arc_fitter has taken it, module 2's, ... module N-1's (arc_fitter's order).
                       Each click is re-sent with the same stamp every 0.5 s until arc_fitter
                       answers on ``tip_offset_status`` (a one-shot message can be lost before
                       DDS has matched the reader), and clicked afresh if the answer was "no
                       end-effector marker seen yet".
  ``sim/fault_events`` SimFault, reliable: each fault scheduled from ``sim/fault``, its header stamp
                       the capture stamp it starts at (the soak's record of what was hidden when).
  ``/diagnostics``     DiagnosticArray: status "arm_simulator: commands" — WARN once the command
                       stream has stopped for ``command_timeout_s`` (the motors stop, as a board's
                       watchdog would stop them), and for 2 s after a malformed command.
Subscribes (besides the commands or the tendon state)
  ``tip_offset_status`` TipOffsetStatus, reliable + transient local: arc_fitter's answer.
  ``sim/fault``        SimFault, reliable: a camera fault to inject from the next frame on (sim/faults.py):
                       an occluded marker, dropped frames, a frozen camera, a jump in the stamps.
Parameters
  :data:`origami_arm_vs.sim.simulator.SIMULATOR_PARAMETERS` (doc/parameters.md); the simulator's
  defaults are an ideal rig, config/params.yaml makes it an imperfect one.
Frames
  image pixels of ``frame_id`` (u right, v down); tendon space in mm.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import CameraInfo, Image, JointState
from origami_arm_vs_msgs.msg import MarkerPoses, ModuleArcs, SimFault, TipOffsetStatus
from std_msgs.msg import Float64MultiArray

from origami_arm_vs.diagnostics import OK, WARN, Status
from origami_arm_vs.sim import faults as camera_faults
from origami_arm_vs.sim.pinhole import CameraPose
from origami_arm_vs.vision.camera_info import from_intrinsics
from origami_arm_vs.errors import OrigamiArmError
from origami_arm_vs.parameters import from_parameters
from origami_arm_vs.vision.image import from_array
from origami_arm_vs.sim.render import RenderConfig, render_frame
from origami_arm_vs.sim.simulator import SIMULATOR_PARAMETERS, ArmSimulator, SimConfig
from origami_arm_vs.nodes.common import (GraphNode, LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS, Diagnostics, camera_info_msg,
                                         declare_parameters,
                                         obstacles,
                     encode, image_msg,
                     marker_poses_values,
                     now_s, s_to_stamp, spin)


def marker_values(frame, side_mm: float, stamp: float) -> dict:
    """MarkerPoses fields for one simulated frame (undetected marker → flag 0, zeros)."""
    def det(pose, corners):
        return (pose, corners) if pose is not None and corners is not None else None
    return marker_poses_values(stamp, side_mm, det(frame.base, frame.base_corners_px),
                               det(frame.ee, frame.ee_corners_px))


#: The simulated user's tip click: re-sent this often (s) until answered, at most this many sends
#: (per module's click).
CLICK_RESEND_S = 0.5
CLICK_SENDS = 40


class ArmSimulatorNode(GraphNode):
    def __init__(self):
        super().__init__("arm_simulator")
        prm = declare_parameters(self, SIMULATOR_PARAMETERS)
        self.step_rate = prm["step_rate_hz"]
        self.command_timeout = prm["command_timeout_s"]
        state_rate = prm["state_rate_hz"]
        self.auto_click = prm["auto_tip_click"]
        self.click_delay = prm["tip_click_delay_s"]
        self.frame_id = prm["frame_id"]
        self.tendon_source = prm["tendon_source"]
        self.render = prm["render_images"]
        n = prm["n_modules"]
        try:
            cfg = from_parameters(SimConfig, prm, n_modules=n, camera_pose=from_parameters(CameraPose, prm),
                                  latency_s=(prm["latency_min_s"], prm["latency_max_s"]))
        except OrigamiArmError as exc:
            self.get_logger().fatal(f"bad simulator parameters: {exc}")
            raise SystemExit(2)
        self.sim = ArmSimulator(cfg)
        self.n = n
        self.cmd = np.zeros(2 * n)
        self.cmd_time = -math.inf
        self.t0 = now_s(self)
        self.markers_pub = None if self.render else self.create_publisher(MarkerPoses, "markers", SENSOR_QOS)
        self.image_pub = self.create_publisher(Image, "camera/image_raw", SENSOR_QOS) if self.render else None
        self.info_pub = self.create_publisher(CameraInfo, "camera/camera_info", SENSOR_QOS) if self.render else None
        self.camera_info = from_intrinsics(cfg.intrinsics)
        try:
            self.render_cfg = from_parameters(
                RenderConfig, prm, width=cfg.intrinsics.width, height=cfg.intrinsics.height,
                obstacles=tuple((o.centre[0], o.centre[1], o.radius) for o in obstacles(self, prm)))
        except OrigamiArmError as exc:
            self.get_logger().fatal(f"bad rendering parameters: {exc}")
            raise SystemExit(2)
        self.image_rng = np.random.default_rng(cfg.seed + 1)
        self.follow = self.tendon_source == "state"
        self.followed = None   # (lengths, velocities) of the newest tendons/state, in hil mode
        self.state_pub = None if self.follow else self.create_publisher(JointState, "tendons/state", RELIABLE_QOS)
        self.truth_pub = self.create_publisher(ModuleArcs, "sim/ground_truth", RELIABLE_QOS)
        self.click_pub = self.create_publisher(PointStamped, "tip_click", RELIABLE_QOS)
        if self.follow:
            self.create_subscription(JointState, "tendons/state", self.on_tendon_state, RELIABLE_QOS)
        else:
            self.create_subscription(Float64MultiArray, "tendons/command", self.on_command, RELIABLE_QOS)
        # The state is published from the step (at most once per step), not from a timer of its own:
        # every timer is one more executor wake-up, the cost that dominates a node (doc/design.md §5).
        self.create_timer(1.0 / self.step_rate, self.on_step)
        self.state_period = 1.0 / state_rate
        self.state_due = 0.0         # simulated time (s) the next tendons/state is due
        # A one-module arm has no boundary to click (its tip is the end-effector marker's point).
        self.clicked = not self.auto_click or n < 2
        self.click_module = 0        # 0-based: whose tip the next simulated click is on
        self.click_in_order: set[int] = set()   # modules arc_fitter set from their own tip since it set module 0
        self.clicks_taken = 0        # accepted clicks; bounded, in case arc_fitter's n_modules is another
        self.click = None            # the click waiting for arc_fitter's answer, when its next send is due
        self.click_next = 0.0
        self.click_sends = 0
        self.create_subscription(TipOffsetStatus, "tip_offset_status", self.on_tip_status, LATCHED_QOS)
        self.faults = camera_faults.CameraFaults()
        self.last_image = None      # the newest image delivered (a frozen camera repeats it)
        self.fault_events = self.create_publisher(SimFault, "sim/fault_events", RELIABLE_QOS)
        self.create_subscription(SimFault, "sim/fault", self.on_fault, RELIABLE_QOS)
        self.bad_command_at = -1e9
        self.commanded = False
        self.diag = Diagnostics(self, "commands", tick=self.on_health)
        self.get_logger().info(
            f"simulating {n} modules, camera tilt {cfg.camera_pose.tilt_deg}°, noise {cfg.pixel_noise_px} px, "
            f"latency {cfg.latency_s} s, tendon offset error {cfg.offset_error}")

    def on_command(self, msg: Float64MultiArray) -> None:
        v = np.asarray(msg.data, dtype=float)
        if v.shape != (2 * self.n,) or not np.all(np.isfinite(v)):
            self.get_logger().warn(
                f"ignored a tendon command with {v.size} values (need {2 * self.n} finite mm/s)",
                throttle_duration_sec=2.0)
            self.bad_command_at = time.monotonic()
            return
        self.cmd, self.cmd_time, self.commanded = v, now_s(self), True

    def on_health(self) -> None:
        age = now_s(self) - self.cmd_time
        if time.monotonic() - self.bad_command_at < 2.0:
            self.diag.update(Status(WARN, "malformed tendon commands ignored (within 2 s)"))
        elif self.commanded and age > self.command_timeout:
            self.diag.update(Status(WARN, f"no tendon command for {age:.1f} s: motors stopped"))
        else:
            self.diag.update(Status(OK, "commands arriving" if self.commanded else "no command yet"))

    def on_fault(self, msg: SimFault) -> None:
        """Schedule a camera fault from the next frame on and echo it, stamped with its start."""
        start = self.sim.t
        try:
            fault = camera_faults.Fault(int(msg.kind), start, float(msg.duration_s), float(msg.value))
        except OrigamiArmError as exc:
            self.get_logger().warn(f"ignored a sim/fault: {exc}")
            return
        self.faults.add(fault)
        self.get_logger().info(f"fault injected: {fault.name} for {fault.duration_s:.2f} s"
                               + (f", stamps off by {fault.value:+.2f} s" if fault.value else ""))
        echo = SimFault(kind=msg.kind, duration_s=fault.duration_s, value=fault.value)
        s_to_stamp(self.t0 + start, echo.header.stamp)
        echo.header.frame_id = self.frame_id
        self.fault_events.publish(echo)

    def on_tendon_state(self, msg: JointState) -> None:
        names = [f"m{i + 1}_{c}" for i in range(self.n) for c in ("tendon1", "tendons23")]
        try:
            idx = ([list(msg.name).index(n) for n in names] if list(msg.name) != names and msg.name
                   else list(range(2 * self.n)))
            L = np.array([msg.position[i] for i in idx], dtype=float)
            V = (np.array([msg.velocity[i] for i in idx], dtype=float) if len(msg.velocity) == len(msg.position)
                 else np.zeros(2 * self.n))
        except (ValueError, IndexError):
            L = np.array([])
        if L.shape != (2 * self.n,) or not np.all(np.isfinite(L)) or not np.all(np.isfinite(V)):
            self.get_logger().warn(f"ignored a tendon state without {2 * self.n} finite positions named {names}",
                                   throttle_duration_sec=2.0)
            return
        self.followed = (L, V)

    def on_step(self) -> None:
        t = now_s(self) - self.t0
        dt = t - self.sim.t
        if dt <= 0:
            return
        # A stale command stream stops the motors, as the firmware watchdog would.
        cmd = self.cmd if now_s(self) - self.cmd_time <= self.command_timeout else np.zeros(2 * self.n)
        if self.follow:   # hil: the arm holds its last measured lengths until a state arrives
            L, V = self.followed if self.followed is not None else (self.sim.tendon_lengths(), np.zeros(2 * self.n))
            self.sim.follow(L, V, min(dt, 0.2))
        else:
            self.sim.step(cmd, min(dt, 0.2))
        if self.sim.t >= self.state_due:
            self.on_state()
            # On the grid of state periods, without a burst after a late step.
            self.state_due = max(self.state_due + self.state_period, self.sim.t)
        side = self.sim.config.marker_side_mm
        frames = self.sim.poll_frames()
        if self.render:
            # One rendered image per step at most: the newest state, stamped as captured now
            # (the rendered path has no simulated delivery latency beyond DDS and the tracker).
            if frames:
                self._publish_image(now_s(self))
        else:
            for frame in frames:
                frame = self.faults.apply(frame)
                if frame is None:
                    continue   # dropped
                self.markers_pub.publish(encode("MarkerPoses", {**marker_values(frame, side, self.t0 + frame.stamp),
                                                                "frame_id": self.frame_id}))
        if not self.clicked and t >= self.click_delay:
            click = PointStamped()
            s_to_stamp(now_s(self), click.header.stamp)
            click.header.frame_id = self.frame_id
            click.point.x, click.point.y = (float(x) for x in self.sim.shrunk_tip_click_px(self.click_module))
            self.click, self.click_next, self.clicked = click, t, True
            self.get_logger().info(f"simulated tip click on module {self.click_module + 1}'s tip at "
                                   f"({click.point.x:.1f}, {click.point.y:.1f}) px")
        if self.click is not None and t >= self.click_next:
            if self.click_sends >= CLICK_SENDS:
                self.get_logger().error(f"no answer from arc_fitter to the simulated tip click after {CLICK_SENDS} "
                                        "sends: is it running?")
                self.click = None
            else:
                self.click_pub.publish(self.click)
                self.click_sends += 1
                self.click_next = t + CLICK_RESEND_S

    def on_tip_status(self, msg) -> None:
        c = self.click
        if c is None or (msg.click_stamp.sec, msg.click_stamp.nanosec) != (c.header.stamp.sec, c.header.stamp.nanosec):
            return
        self.click = None
        if msg.accepted:
            self.get_logger().info(f"arc_fitter took the simulated tip click as module {msg.module + 1}'s "
                                   f"({self.click_sends} send(s))")
            self._next_click(int(msg.module))
        elif msg.reason == TipOffsetStatus.REASON_NO_EE_MARKER and self.click_sends < CLICK_SENDS:
            self.clicked, self.click_delay = False, now_s(self) - self.t0 + CLICK_RESEND_S   # too early: again
        else:
            self.get_logger().error(f"arc_fitter refused the simulated tip click (reason {msg.reason})")

    def _next_click(self, module: int) -> None:
        """After arc_fitter set ``module``'s offset (0-based): click the next boundary's tip, or stop
        once every boundary was set from its own tip. arc_fitter picks the boundary (its order,
        which may start mid-way when it reloaded a part of a calibration); a click it put on
        another module than the one clicked is redone by going round once more: after the last
        boundary it starts over at module 1."""
        tips = self.n - 1
        if module == 0:
            self.click_in_order = set()
        if module == self.click_module:
            self.click_in_order.add(module)
        else:
            self.get_logger().warn(f"arc_fitter set module {module + 1}'s tip offset from a click on module "
                                   f"{self.click_module + 1}'s tip (it held earlier offsets): clicking on in its order")
        self.clicks_taken += 1
        if module + 1 < tips:
            nxt = module + 1
        elif self.click_in_order >= set(range(tips)):
            self.get_logger().info(f"simulated tip clicks done: all {tips} module tip(s) set")
            return
        else:
            nxt = 0   # arc_fitter starts over at module 1 after the last: redo them all in order
        if self.clicks_taken >= 2 * tips + 1:
            self.get_logger().error("the simulated tip clicks do not line up with arc_fitter's order: is its "
                                    f"n_modules {self.n} too? stopped clicking")
            return
        self.click_module, self.click_sends = nxt, 0
        self.clicked, self.click_delay = False, now_s(self) - self.t0 + CLICK_RESEND_S

    def _publish_image(self, stamp: float) -> None:
        t, faults = self.sim.t, self.faults
        if faults.active(camera_faults.DROP_FRAMES, t):
            return
        if faults.active(camera_faults.FREEZE_CAMERA, t) and self.last_image is not None:
            img = self.last_image
        else:
            img = render_frame(self.sim, self.render_cfg, rng=self.image_rng)
            truth = None
            for kind, key in ((camera_faults.OCCLUDE_BASE, "base_marker_corners_px"),
                              (camera_faults.OCCLUDE_EE, "ee_marker_corners_px")):
                if faults.active(kind, t):
                    truth = truth or self.sim.ground_truth()
                    corners = getattr(truth, key)
                    if corners is not None:   # a grey patch over the marker, a margin around it
                        c = np.asarray(corners, dtype=float)
                        grown = c.mean(axis=0) + 1.4 * (c - c.mean(axis=0))
                        cv2.fillConvexPoly(img, np.round(grown).astype(np.int32), (128, 128, 128))
            self.last_image = img
        jump = faults.active(camera_faults.STAMP_JUMP, t)
        stamp = stamp + (jump.value if jump is not None else 0.0)
        faults.faults = [f for f in faults.faults if f.end_s > t - 1.0]
        f = from_array(img, "bgr8")
        self.image_pub.publish(image_msg(f, stamp, self.frame_id))
        self.info_pub.publish(camera_info_msg(self.camera_info, stamp, self.frame_id))

    def on_state(self) -> None:
        stamp = self.t0 + self.sim.t
        js = JointState()
        s_to_stamp(stamp, js.header.stamp)
        js.name = [f"m{i + 1}_{c}" for i in range(self.n) for c in ("tendon1", "tendons23")]
        js.position = [float(x) for x in self.sim.tendon_lengths().ravel()]
        js.velocity = [float(x) for x in self.sim.tendon_velocities().ravel()]
        if self.state_pub is not None:
            self.state_pub.publish(js)
        if self.truth_pub.get_subscription_count() == 0:
            return   # the truth is for tests and plots: its projection is not worth computing for nobody
        gt = self.sim.ground_truth()
        self.truth_pub.publish(encode("ModuleArcs", {
            "stamp": stamp, "frame_id": self.frame_id, "n_modules": self.n, "active": 0,
            "base_u": tuple(p.u for p in gt.module_bases_pose_px),
            "base_v": tuple(p.v for p in gt.module_bases_pose_px),
            "base_psi": tuple(p.psi for p in gt.module_bases_pose_px),
            "s": tuple(float(x) for x in gt.features_px[:, 0]),
            "kappa": tuple(float(x) for x in gt.features_px[:, 1]),
            "frozen": (False,) * self.n}))


def main(args=None) -> int:
    return spin(ArmSimulatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
