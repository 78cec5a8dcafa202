"""servo_controller — the adaptive Jacobian shape servo of the active module (paper eqs. 4–6),
then, once growth is done, the tip alignment on every channel (doc/design.md §3).

Subscribes
  ``features``        Features, sensor-data: measured [s, kappa] of the active module and the
                      end-effector pose, stamped with the frames' capture time (latency is
                      compensated from that stamp).
  ``reference``       Reference, reliable: f*, fdot*, active module, phase; none newer than
                      ``max_reference_age_s`` (the generator is gone) → command zero. The age is
                      that of its own stamp (the generator's clock: one machine or synchronized
                      clocks), not of its arrival: a backlog delivered late is old data.
  ``desired_shape``   DesiredShape, reliable + transient local: the goal pose, s*, kappa* and the
                      image scale per module (length scale and initial Jacobian guess).
  ``tendons/state``   sensor_msgs/JointState: tendon lengths (mm), for the limit clip.
Publishes
  ``tendons/command``   std_msgs/Float64MultiArray, reliable: 4 tendon velocities (mm/s), order
                        [m1 tendon 1, m1 tendons 2+3, m2 tendon 1, m2 tendons 2+3]; while growing,
                        the channels of modules other than the active one are held at 0; while
                        aligning the tip (reference phase HOLDING), every channel moves; while
                        shrinking back before a new goal (phase SHRINKING), the active module's
                        channels retract in tendon space (control/shrink.py).
  ``controller_state``  ControllerState, reliable: error, J, saturation, status, both stamps, and
                        the measured tip error against the goal.
  ``/diagnostics``      DiagnosticArray: status "servo_controller: command" — WARN while the command is
                        held at zero for want of data (stale or invalid measurement, no tendon state),
                        after STOP, or for 2 s after a malformed message; at once on a change.
Services (std_srvs/Trigger)
  ``stop``: zero the command at once and keep it zero until ``resume``; ``resume``.
Parameters
  :data:`origami_arm_vs.control.servo.SERVO_NODE_PARAMETERS`, the ``tip_align_*`` ones included
  (doc/parameters.md).
Frames
  image pixels; tendon space mm.
"""

from __future__ import annotations

import time

import numpy as np
from rclpy.duration import Duration
from sensor_msgs.msg import JointState
from origami_arm_vs_msgs.msg import ControllerState, DesiredShape, Features, Reference
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from origami_arm_vs.errors import OrigamiArmError
from origami_arm_vs.control.grow import SERVOING, JacobianRestart
from origami_arm_vs.control.sequencer import Phase
from origami_arm_vs.control.servo import SERVO_NODE_PARAMETERS, AdaptiveServo, Measurement, ServoConfig
from origami_arm_vs.control.shrink import ShrinkRule
from origami_arm_vs.control.tip_align import TipAlignConfig, TipStage, pose_mean, tip_error
from origami_arm_vs.model.arc import Pose
from origami_arm_vs.parameters import from_parameters
from origami_arm_vs.diagnostics import OK, WARN, Status
from origami_arm_vs.nodes.common import (GraphNode,
                                         LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS, Diagnostics, declare_parameters,
                                         decode_or_warn, encode, now_s, spin, tendon_lengths)

STATUS = {"ok": "STATUS_OK", "stale": "STATUS_STALE", "invalid": "STATUS_INVALID",
          "no_tendon_state": "STATUS_NO_TENDON_STATE", "inactive": "STATUS_INACTIVE", "hold": "STATUS_HOLD",
          "switching": "STATUS_SWITCHING", "stopped": "STATUS_STOPPED", "aligning": "STATUS_ALIGNING",
          "shrinking": "STATUS_SHRINKING", "no_reference": "STATUS_STALE"}
#: Statuses in which the command is zero for want of data or by STOP: WARN on /diagnostics.
WARN_TEXT = {"stale": "command zero: no fresh measurement",
             "invalid": "command zero: unusable measurement or reference",
             "no_tendon_state": "command zero: no tendon state",
             "no_reference": "command zero: no reference (is reference_generator running?)",
             "stopped": "command zero: stopped (STOP or shutdown)"}
#: A malformed message keeps the status at WARN this long (s), so a burst is seen on /diagnostics.
GARBAGE_SHOWN_S = 2.0


class ServoControllerNode(GraphNode):
    def __init__(self):
        super().__init__("servo_controller")
        prm = declare_parameters(self, SERVO_NODE_PARAMETERS)
        rate = prm["control_rate_hz"]
        try:
            self.cfg = from_parameters(ServoConfig, prm)
            tip_cfg = from_parameters(TipAlignConfig, prm).limited_as(self.cfg)
            self.shrink = from_parameters(ShrinkRule, prm, shrunk_mm=self.cfg.tendon_min_mm + self.cfg.limit_margin_mm)
        except OrigamiArmError as exc:
            self.get_logger().fatal(f"bad servo parameters: {exc}")
            raise SystemExit(2)
        self.offset_mm = prm["tendon_offset_mm"]
        self.j0_gain = prm["initial_jacobian_gain"]
        self.state_timeout = prm["tendon_state_timeout_s"]
        self.max_ref_age = prm["max_reference_age_s"]
        self.input_timeout = prm["input_timeout_s"]
        self.ref_time = -1e9      # the newest reference's stamp, at most its arrival (ROS time, s)
        self.restart = JacobianRestart(self.offset_mm, self.j0_gain)
        self.servo = AdaptiveServo(self.cfg)
        self.tip = TipStage(tip_cfg, prm["n_modules"])
        self.tip_refused = False     # the aligner could not start for this shape: hold the features
        self.ee: tuple[float, Pose] | None = None   # newest measured end-effector pose (stamp s, px/rad)
        self.dt = 1.0 / rate
        self.n = prm["n_modules"]
        self.shape = None
        self.ref = None
        self.active = -1
        self.features: list[Measurement] = []
        self.feature_module = -1
        self.lengths = None
        self.lengths_time = -1e9
        self.stopped = False
        self.cmd_pub = self.create_publisher(Float64MultiArray, "tendons/command", RELIABLE_QOS)
        self.state_pub = self.create_publisher(ControllerState, "controller_state", RELIABLE_QOS)
        self.create_subscription(Features, "features", self.on_features, SENSOR_QOS)
        self.create_subscription(Reference, "reference", self.on_reference, RELIABLE_QOS)
        self.create_subscription(DesiredShape, "desired_shape", self.on_shape, LATCHED_QOS)
        self.create_subscription(JointState, "tendons/state", self.on_tendons, RELIABLE_QOS)
        self.create_service(Trigger, "stop", self.on_stop)
        self.create_service(Trigger, "resume", self.on_resume)
        self.garbage_at = -1e9
        self.features_at = None   # when features last arrived (ROS time, s)
        self.diag = Diagnostics(self, "command")
        self.timer = self.create_timer(self.dt, self.on_tick)

    def _decode(self, name: str, msg):
        out = decode_or_warn(self, name, msg)
        if out is None:
            self.garbage_at = time.monotonic()
        return out

    def on_features(self, msg) -> None:
        f = self._decode("Features", msg)
        if f is not None:
            self.features_at = now_s(self)
            ee = Pose(f["ee_u"], f["ee_v"], f["ee_psi"]) if f["ee_valid"] else None
            self.features.append((int(f["active"]), Measurement(f["stamp"], (f["s"], f["kappa"])), ee))

    def on_reference(self, msg) -> None:
        ref = self._decode("Reference", msg)
        if ref is not None:
            # By its stamp: a servo behind on its queue (a loaded machine) must not take a reference
            # published before the generator died for a live one (soak: still OK 1.4 s after the
            # kill). A stamp ahead of this clock counts from its arrival.
            self.ref, self.ref_time = ref, min(float(ref["stamp"]), now_s(self))

    def on_shape(self, msg) -> None:
        s = self._decode("DesiredShape", msg)
        if s is None:
            return
        arrays = ("base_u", "base_v", "base_psi", "s_star", "kappa_star", "px_per_mm")
        if not (all(len(s[a]) == s["n_modules"] for a in arrays)
                and all(x > 0 for x in s["px_per_mm"] + s["s_star"])):
            self.get_logger().warn("ignored a desired shape with inconsistent arrays or scales")
            return
        replan = self.shape is not None and all(self.shape[k] == s[k] for k in ("goal_u", "goal_v", "goal_psi"))
        self.shape = s
        if replan:
            # The same goal planned again (at a switch, from the measured tip; after a stall): the
            # modules grown so far keep what their Jacobians learned, for the tip alignment.
            return
        self.active = -1  # a new goal restarts the Jacobian of whatever module grows next
        self.tip.stop()
        self.tip_refused = False

    def on_tendons(self, msg: JointState) -> None:
        lengths = tendon_lengths(self, msg, self.n)
        if lengths is None:
            self.garbage_at = time.monotonic()
        else:
            self.lengths, self.lengths_time = lengths, now_s(self)

    def on_stop(self, _req, res):
        self.stopped = True
        self._publish(np.zeros(2 * self.n), None, now_s(self), "stopped")
        self.get_logger().warn("STOP: command zeroed until resume")
        res.success, res.message = True, "stopped: commands are zero until the resume service is called"
        return res

    def stop_outputs(self) -> None:
        """Called once on the way out (Ctrl-C, SIGTERM, SIGHUP, the launcher's death): no tick
        after this, and one zero command so the actuators do not keep the last speed."""
        self.destroy_timer(self.timer)
        self._publish(np.zeros(2 * self.n), None, now_s(self), "stopped")
        # The context goes down right after this: give the zero a moment to be acknowledged.
        self.cmd_pub.wait_for_all_acked(Duration(seconds=0.3))

    def on_resume(self, _req, res):
        was, self.stopped = self.stopped, False
        res.success, res.message = True, "resumed" if was else "was not stopped"
        return res

    def _publish(self, cmd, out, t, status, meas_stamp=0.0, active=0) -> None:
        self.cmd_pub.publish(Float64MultiArray(data=[float(x) for x in cmd]))
        J = out.jacobian.ravel() if out is not None else np.zeros(4)
        err = out.error if out is not None else np.zeros(2)
        sat = out.saturated if out is not None else np.zeros(2, dtype=bool)
        lim = out.at_limit if out is not None else np.zeros(2, dtype=bool)
        tip = self._tip_error(t)
        self.state_pub.publish(encode("ControllerState", {
            "stamp": t, "measurement_stamp": float(meas_stamp), "active": int(active),
            "error_s": float(err[0]), "error_kappa": float(err[1]), "jacobian": tuple(float(x) for x in J),
            "saturated": tuple(int(x) for x in sat), "at_limit": tuple(int(x) for x in lim),
            "updated": int(out.updated) if out is not None else 0,
            "status": getattr(ControllerState, STATUS.get(status, "STATUS_HOLD")),
            "tip_valid": tip is not None, "tip_error_px": tip[0] if tip else 0.0,
            "tip_error_deg": tip[1] if tip else 0.0}))
        quiet = None if self.features_at is None else t - self.features_at
        if status in WARN_TEXT:
            self.diag.update(Status(WARN, WARN_TEXT[status], (("status", status),)))
        elif self.shape is not None and quiet is not None and quiet > self.input_timeout:
            # Holding or switching needs no measurement, but a feature stream that stopped is a
            # fault all the same (is arc_fitter running?): say so before it matters.
            self.diag.update(Status(WARN, f"no features for {quiet:.1f} s (is arc_fitter running?)",
                                    (("status", status),)))
        elif self.ref is not None and t - self.ref_time > self.input_timeout:
            self.diag.update(Status(WARN, f"no reference for {t - self.ref_time:.1f} s "
                                          "(is reference_generator running?)", (("status", status),)))
        elif time.monotonic() - self.garbage_at < GARBAGE_SHOWN_S:
            self.diag.update(Status(WARN, f"malformed messages ignored (within {GARBAGE_SHOWN_S:g} s)"))
        else:
            self.diag.update(Status(OK, status, (("status", status),)))

    def _tip_error(self, t: float) -> tuple[float, float] | None:
        """Newest measured end-effector pose against the goal (px, deg), if recent enough."""
        if self.ee is None or self.shape is None or t - self.ee[0] > self.cfg.max_measurement_age_s:
            return None
        s = self.shape
        return tip_error(Pose(s["goal_u"], s["goal_v"], s["goal_psi"]), self.ee[1])

    def on_tick(self) -> None:
        t = now_s(self)
        feats, self.features = self.features, []
        ref = self.ref
        ee = [(m.stamp, p) for _, m, p in feats if p is not None]
        if ee:
            self.ee = (float(np.mean([st for st, _ in ee])), Pose(*pose_mean([p for _, p in ee])))
        if self.stopped or ref is None or self.shape is None:
            self._publish(np.zeros(2 * self.n), None, t, "stopped" if self.stopped else "inactive")
            return
        if t - self.ref_time > self.max_ref_age:
            self.get_logger().warn(f"command zeroed: no reference for {t - self.ref_time:.1f} s",
                                   throttle_duration_sec=2.0)
            self._publish(np.zeros(2 * self.n), None, t, "no_reference", active=int(ref["active"]))
            return
        phase, i = Phase.of(ref["phase"]), int(ref["active"])
        meas = Measurement.mean([m for k, m, _ in feats if k == i])
        if phase == Phase.SHRINKING:
            self._shrink(t, i)
            return
        if self.restart.due(phase, i, self.active) and meas is not None and i < self.shape["n_modules"]:
            try:
                J0 = self.restart.guess(self.shape["px_per_mm"][i], meas.f[0], self.shape["kappa_star"][i])
                if self.active >= 0:
                    self.tip.remember(self.active, self.servo.jacobian)  # what module `active` learned
                self._guess_unlearned(i)
                self.servo.activate(J0, self.shape["s_star"][i], t)  # reset at the switch (§III-D)
            except OrigamiArmError as exc:
                self.get_logger().error(f"cannot start servoing module {i + 1}: {exc}", throttle_duration_sec=2.0)
                self._publish(np.zeros(2 * self.n), None, t, "invalid", active=i)
                return
            self.active = i
            self.get_logger().info(f"servoing module {i + 1}; Jacobian reset to its initial guess")
        holding = phase == Phase.HOLDING and i == self.active
        if self.tip.aligner.active and not holding:
            self.tip.stop()
        if self.tip.due(holding) and not self.tip_refused:
            self._start_alignment(t, i)
        if self.tip.aligner.active:
            self._align(t, i)
            return
        if phase not in SERVOING or i != self.active:
            self.servo.hold(t, "switching" if phase == Phase.SWITCHING else "hold")
            self._publish(np.zeros(2 * self.n), None, t, "switching" if phase == Phase.SWITCHING else "hold", active=i)
            return
        lengths = self.lengths[i] if self._lengths_fresh(t) else None
        try:
            out = self.servo.step(t, meas, (ref["s_ref"], ref["kappa_ref"]), (ref["s_dot_ref"], ref["kappa_dot_ref"]),
                                  lengths, self.dt)
        except OrigamiArmError as exc:
            self.get_logger().error(f"servo step refused: {exc}", throttle_duration_sec=2.0)
            self._publish(np.zeros(2 * self.n), None, t, "invalid", active=i)
            return
        if out.status != "ok":
            self.get_logger().warn(f"command zeroed: {out.status}", throttle_duration_sec=2.0)
        cmd = np.zeros(2 * self.n)
        cmd[2 * i:2 * i + 2] = out.v
        self._publish(cmd, out, t, out.status, meas.stamp if meas is not None else 0.0, i)

    def _guess_unlearned(self, i: int) -> None:
        """Modules before ``i`` whose Jacobian this process never learned (it started after they
        grew: a respawn) get their initial guess at the desired shape, so the tip alignment can
        still start; it adapts from there."""
        s = self.shape
        for k in range(min(i, s["n_modules"])):
            if self.tip.module_jacobians[k] is None:
                self.tip.remember(k, self.restart.guess(s["px_per_mm"][k], s["s_star"][k], s["kappa_star"][k]))
                self.get_logger().warn(f"module {k + 1} grew before this servo started: the tip alignment will "
                                       "start from its initial Jacobian guess")

    def _shrink(self, t: float, i: int) -> None:
        """Retract module ``i`` to shrunk in tendon space (the reference generator says which);
        zero without fresh tendon state. Whatever grows next restarts its Jacobian."""
        self.tip.stop()
        self.active = -1
        if not self._lengths_fresh(t) or not 0 <= i < self.n:
            self.get_logger().warn("command zeroed while shrinking: no tendon state", throttle_duration_sec=2.0)
            self._publish(np.zeros(2 * self.n), None, t, "no_tendon_state", active=max(i, 0))
            return
        self._publish(self.shrink.command(self.lengths, i, self.dt), None, t, "shrinking", active=i)

    def _lengths_fresh(self, t: float) -> bool:
        return self.lengths is not None and t - self.lengths_time <= self.state_timeout

    def _start_alignment(self, t: float, i: int) -> None:
        s = self.shape
        self.tip.remember(i, self.servo.jacobian)
        try:
            self.tip.start(Pose(s["goal_u"], s["goal_v"], s["goal_psi"]),
                           Pose(s["base_u"][0], s["base_v"][0], s["base_psi"][0]),
                           list(zip(s["s_star"], s["kappa_star"])), t)
        except OrigamiArmError as exc:
            self.tip_refused = True
            self.get_logger().error(f"tip alignment not started (holding the features instead): {exc}")
            return
        self.get_logger().info("growth done: aligning the measured tip pose onto the goal with every channel")

    def _align(self, t: float, i: int) -> None:
        """One tip-alignment step: every channel; zero on stale pose or missing tendon state."""
        aligner = self.tip.aligner
        stamp = self.ee[0] if self.ee is not None else None
        if not self._lengths_fresh(t):
            aligner.hold(t)
            self.get_logger().warn("command zeroed: no tendon state", throttle_duration_sec=2.0)
            self._publish(np.zeros(2 * self.n), None, t, "no_tendon_state", active=i)
            return
        was_done = aligner.done
        # The aligner uses a pose only when its stamp is newer than the last one it used.
        pose = None if self.ee is None else np.array([self.ee[1].u, self.ee[1].v, self.ee[1].psi])
        v, _ = aligner.step(t, stamp, pose, self.lengths, self.dt)
        if not aligner.fresh(t):
            self.get_logger().warn("command zeroed: no fresh end-effector pose", throttle_duration_sec=2.0)
            self._publish(np.zeros(2 * self.n), None, t, "stale", active=i)
            return
        if aligner.done and not was_done:
            tip = self._tip_error(t)
            where = f": {tip[0]:.2f} px, {tip[1]:.2f} deg from the goal" if tip else ""
            if aligner.aligned:
                self.get_logger().info("tip aligned" + where)
            else:
                self.get_logger().warn(f"tip alignment gave up after {aligner.config.max_time_s:g} s{where}; "
                                       "holding there")
        self._publish(v, None, t, "hold" if aligner.done else "aligning", stamp or 0.0, i)


def main(args=None) -> int:
    return spin(ServoControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
