"""tendon_driver — the only thing that talks to the tendon actuator board (serial, pyserial).

Protocol: msg_defs/tendon_wire_protocol.md. Link logic (connection, handshake, limits, staleness,
keep-alive): :class:`origami_arm_vs.driver.serial_link.TendonLink`; this node only adapts it to ROS. The
port is read without blocking from a timer (``poll_rate_hz``).

Subscribes
  ``tendons/command``  std_msgs/Float64MultiArray, reliable: 2·n_modules tendon-length velocities
                       (mm/s), [m1 tendon 1, m1 tendons 2+3, m2 tendon 1, …]; + = lengthen.
                       None for ``command_timeout_s`` → the motors are stopped.
Publishes
  ``tendons/state``    sensor_msgs/JointState, reliable: one joint per channel (``joint_names``),
                       positions = tendon lengths (mm), velocities (mm/s); one message per fresh
                       telemetry frame only (nothing while the board is silent or unplugged),
                       stamped with the time the board sampled it (board clock mapped to host
                       time by the least-delayed recent frame).
  ``/diagnostics``     diagnostic_msgs/DiagnosticArray: one status "tendon_driver: board link"
                       (hardware_id = serial_port) — connection, last telemetry age, telemetry rate,
                       faults, CRC error count, refusals, command round-trip time; checked at
                       ``diagnostics_rate_hz`` and on every connection change, sent at once when
                       the level or message changes (at most every 50 ms), else once a period
                       (nodes/common.Diagnostics, as every node).
Services (std_srvs/Trigger)
  ``~/stop``           brake now and ignore commands until ``~/resume`` (whatever the controller
                       keeps publishing); ``~/resume``.
Parameters
  :data:`origami_arm_vs.driver.serial_link.DRIVER_PARAMETERS` (doc/parameters.md).
Frames
  none (tendon space, mm).
"""

from __future__ import annotations

import time

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from origami_arm_vs.errors import OrigamiArmError
from origami_arm_vs.driver.serial_link import DRIVER_PARAMETERS, ERROR, WARN, LinkConfig, TendonLink
from origami_arm_vs.driver.channels import ChannelMap, channel_names
from origami_arm_vs.diagnostics import Status
from origami_arm_vs.nodes.common import (GraphNode,
                                         RELIABLE_QOS, Diagnostics, declare_parameters, now_s, s_to_stamp, spin)
from origami_arm_vs.parameters import from_parameters


class TendonDriverNode(GraphNode):
    def __init__(self):
        super().__init__("tendon_driver")
        prm = declare_parameters(self, DRIVER_PARAMETERS)
        try:
            cfg = from_parameters(LinkConfig, prm)
            n = 2 * prm["n_modules"]          # two tendon channels per module
            channels = from_parameters(ChannelMap, prm).for_channels(n)
        except OrigamiArmError as exc:
            self.get_logger().fatal(f"bad tendon_driver parameters: {exc}")
            raise SystemExit(2)
        names = list(prm["joint_names"])
        self.joint_names = channel_names(prm["n_modules"]) if names == ["auto"] else names
        poll_rate = prm["poll_rate_hz"]
        diag_rate = prm["diagnostics_rate_hz"]
        if len(self.joint_names) != n or len(set(self.joint_names)) != n or not poll_rate > 0 or not diag_rate > 0:
            self.get_logger().fatal(f"joint_names needs {n} distinct names (2 per module, or auto), got {names}; "
                                    "poll_rate_hz and diagnostics_rate_hz must be > 0")
            raise SystemExit(2)
        self.link = TendonLink(cfg, channels)
        self._published = -1
        self._state = None
        self.state_pub = self.create_publisher(JointState, "tendons/state", RELIABLE_QOS)
        # Sent at once when the level or message changes, else every 1/diagnostics_rate_hz s.
        self.diag = Diagnostics(self, "board link", period_s=1.0 / diag_rate, hardware_id=cfg.port)
        self.create_subscription(Float64MultiArray, "tendons/command", self.on_command, RELIABLE_QOS)
        self.create_service(Trigger, "~/stop", self.on_stop)
        self.create_service(Trigger, "~/resume", self.on_resume)
        self.create_timer(1.0 / poll_rate, self.on_poll)
        self.create_timer(1.0 / diag_rate, self.publish_diagnostics)   # fresh values (ages, rates) each period
        self.get_logger().info(f"tendon board on {cfg.port} at {cfg.baud} baud; telemetry every "
                               f"{cfg.telemetry_period_ms} ms; "
                               f"limits {list(channels.min_mm)}..{list(channels.max_mm)} mm")

    def _log(self, events) -> None:
        log = self.get_logger()
        for level, text in events:   # one call site per severity (rclpy requires it)
            if level >= ERROR:
                log.error(text)
            elif level == WARN:
                log.warn(text)
            else:
                log.info(text)

    def on_command(self, msg: Float64MultiArray) -> None:
        try:
            self._log(self.link.command(msg.data, time.monotonic()))
        except OrigamiArmError as exc:
            self.get_logger().warn(f"ignored a tendon command: {exc}", throttle_duration_sec=2.0)

    def on_poll(self) -> None:
        self._log(self.link.poll(time.monotonic()))
        if self.link.state != self._state:
            self._state = self.link.state
            self.publish_diagnostics()
        if self.link.connected and self.link.telemetry_count != self._published and self.link.lengths_mm is not None:
            self._published = self.link.telemetry_count
            js = JointState()
            s_to_stamp(now_s(self) - (time.monotonic() - self.link.sample_time()), js.header.stamp)
            js.name = self.joint_names
            js.position = [float(x) for x in self.link.lengths_mm]
            js.velocity = [float(x) for x in self.link.velocities_mm_s]
            self.state_pub.publish(js)

    def publish_diagnostics(self) -> None:
        level, message, values = self.link.diagnostics(time.monotonic())
        self.diag.update(Status(level, message, tuple(values.items())))

    def on_stop(self, _req, res):
        self._log(self.link.stop(time.monotonic()))
        self.get_logger().warn("STOP: motors braked; commands ignored until ~/resume")
        res.success = True
        res.message = ("stopped: motors braked, commands ignored until resume" if self.link.connected
                       else "stopped (board not connected): commands ignored until resume")
        return res

    def on_resume(self, _req, res):
        was = self.link.stopped
        self.link.resume(time.monotonic())
        res.success, res.message = True, "resumed" if was else "was not stopped"
        return res

    def destroy_node(self):
        self.link.close()   # brakes the motors on the way out
        return super().destroy_node()


def main(args=None) -> int:
    return spin(TendonDriverNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
