"""The host side of the tendon board link: connection, handshake, commands, limits, watchdogs.

:class:`TendonLink` is driven by its caller's clock (``now``, monotonic s) through :meth:`poll`,
:meth:`command`, :meth:`stop` and :meth:`resume`; it never blocks (the port is opened with
``timeout=0`` and read only as far as bytes are waiting) and never raises for a device problem —
those become its ``state``, a log line in the returned events and the :meth:`diagnostics` report.
The tendon_driver node is a thin adapter around it; tests drive it against the emulator.

Connection states: ``disconnected`` (retry opening the port with exponential back-off, a missing
or busy port is one clear log line per change of reason) → ``handshake`` (HELLO sent, waiting for
INFO; resent, then given up) → ``connected`` (CLEAR_FAULTS, SET_TELEMETRY and STOP sent; commands
forwarded). A read/write error (device unplugged, emulator gone) or no telemetry for
``telemetry_timeout_s`` drops back to ``disconnected``.

Safety while connected:

* command staleness: no command for ``command_timeout_s`` while moving → STOP (brake);
* software limits: every command, and the last one again on every telemetry frame, goes through
  :meth:`ChannelMap.limit`; no command can move a tendon before the first telemetry;
* ``stop()`` brakes and latches: commands are ignored until ``resume()``;
* keep-alive: HEARTBEAT when nothing was sent for ``keepalive_s`` (the board's watchdog stops the
  motors when the host goes silent); a latched watchdog fault is cleared before the next command.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from origami_arm_vs.diagnostics import ERROR, OK, STALE, WARN  # re-exported: the link's levels
from origami_arm_vs.driver import wire
from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.driver.channels import ChannelMap
from origami_arm_vs.parameters import N_MODULES, NOT_A_NUMBER, Param, param, params_of



@dataclass(frozen=True)
class LinkConfig:
    port: str = param("/dev/ttyACM0", NOT_A_NUMBER, "serial device of the tendon board (a stable name: a udev "
                      "rule or /dev/serial/by-id/...; a bare /dev/ttyACMn can change on replug)", name="serial_port")
    baud: int = param(115200, "baud", "serial baud rate", gt=0)
    telemetry_period_ms: int = param(20, "ms", "telemetry period asked of the board", low=wire.TELEMETRY_PERIOD_MS[0],
                                     high=wire.TELEMETRY_PERIOD_MS[1])
    telemetry_timeout_s: float = param(0.3, "s", "no telemetry this long: link lost", gt=0.0)
    command_timeout_s: float = param(0.15, "s", "no command this long: motors stopped", gt=0.0)
    keepalive_s: float = param(0.05, "s", "heartbeat when nothing was sent this long", gt=0.0)
    handshake_timeout_s: float = param(0.5, "s", "wait per HELLO", gt=0.0)
    handshake_tries: int = 3
    retry_min_s: float = param(0.25, "s", "first reconnect delay, doubling up to retry_max_s", gt=0.0)
    retry_max_s: float = param(2.0, "s", "longest reconnect delay", low=0.0)

    def __post_init__(self):
        pos = ("telemetry_timeout_s", "command_timeout_s", "keepalive_s", "handshake_timeout_s",
               "retry_min_s", "retry_max_s")
        for name in pos:
            x = getattr(self, name)
            if not (math.isfinite(x) and x > 0):
                raise ConfigurationError(f"{name} must be > 0 s, got {x}")
        lo, hi = wire.TELEMETRY_PERIOD_MS
        if not lo <= self.telemetry_period_ms <= hi:
            raise ConfigurationError(f"telemetry_period_ms must be {lo}..{hi}, got {self.telemetry_period_ms}")
        if self.telemetry_timeout_s <= self.telemetry_period_ms / 1000.0:
            raise ConfigurationError("telemetry_timeout_s must be longer than the telemetry period")
        if self.retry_max_s < self.retry_min_s or self.handshake_tries < 1 or self.baud <= 0:
            raise ConfigurationError("need retry_max_s >= retry_min_s, handshake_tries >= 1 and baud > 0")


#: tendon_driver's parameters: :class:`LinkConfig`'s, :class:`ChannelMap`'s, then the node's own.
DRIVER_PARAMETERS: tuple[Param, ...] = (
    *params_of(LinkConfig),
    *params_of(ChannelMap),
    N_MODULES,
    Param("joint_names", ("auto",), NOT_A_NUMBER,
          "JointState names of the 2*n_modules channels in order; auto: m<i>_tendon1, m<i>_tendons23 per module"),
    Param("poll_rate_hz", 100.0, "Hz", "how often the port is read", gt=0.0),
    Param("diagnostics_rate_hz", 5.0, "Hz", "diagnostics rate", gt=0.0),
)


def serial_opener(port: str, baud: int):
    """Open ``port`` with pyserial: non-blocking, exclusive (a second user gets 'busy')."""
    import serial  # pyserial; imported here so the protocol core imports without it

    return serial.Serial(port, baud, timeout=0, write_timeout=0, exclusive=True)


def _port_errors():
    try:
        import serial
        return (OSError, serial.SerialException)
    except ImportError:  # pragma: no cover
        return (OSError,)


class TendonLink:
    def __init__(self, cfg: LinkConfig, channels: ChannelMap,
                 opener: Callable[[str, int], object] = serial_opener):
        # Every per-channel field spelled out: a map built with one value for all and n for others.
        self.cfg, self.channels, self._opener = cfg, channels.for_channels(channels.n), opener
        self._errors = _port_errors()
        self.port = None
        self.state = "disconnected"
        self.reason = "not opened yet"
        self.info: Optional[wire.Info] = None
        self.decoder = wire.FrameDecoder()
        self.telemetry: Optional[wire.Telemetry] = None
        self.telemetry_time = -math.inf       # host time of the newest telemetry
        self.telemetry_count = 0
        self.lengths_mm: Optional[np.ndarray] = None
        self.velocities_mm_s: Optional[np.ndarray] = None
        self.stopped = False                  # stop() latch
        self.cmd = np.zeros(channels.n)       # last command from the controller (mm/s)
        self.cmd_time = -math.inf
        self.sent = np.zeros(channels.n)      # what the board was last told (mm/s)
        self.refused = np.zeros(channels.n, dtype=bool)
        self.counters = dict(commands=0, frames_sent=0, bytes_sent=0, bytes_received=0, refused=0,
                             stale_stops=0, ignored_stopped=0, device_errors=0, reconnects=0,
                             watchdog_clears=0)
        self.device_error: Optional[str] = None
        self._seq = 0
        self._last_sent = -math.inf
        self._retry_at = -math.inf
        self._retry_delay = cfg.retry_min_s
        self._hello_at = -math.inf
        self._hello_tries = 0
        self._sent_at: dict[int, float] = {}
        self._rtt_seen = -1
        self.rtt_s: deque = deque(maxlen=500)
        self._rate_window: deque = deque(maxlen=100)
        self._offsets: deque = deque(maxlen=250)   # host arrival − board time, newest 250 frames

    # ------------------------------------------------------------------------- public API
    @property
    def connected(self) -> bool:
        return self.state == "connected"

    @property
    def crc_errors(self) -> int:
        """Frames from the board rejected since start (all connections)."""
        return self.decoder.error_count

    def poll(self, now: float) -> list[tuple[int, str]]:
        """Do what is due at ``now``; returns ``(level, text)`` log events."""
        ev: list[tuple[int, str]] = []
        if self.state == "disconnected":
            if now >= self._retry_at:
                self._try_open(now, ev)
            return ev
        try:
            # At least 1: a hung-up pty/USB port reports "readable" with no data, which pyserial raises.
            data = self.port.read(max(1, self.port.in_waiting))
        except self._errors as exc:
            self._lost(now, f"read failed ({_one_line(exc)}): device unplugged or emulator stopped", ev)
            return ev
        if data:
            self.counters["bytes_received"] += len(data)
            for msg, seq in self.decoder.feed(data):
                self._on_message(msg, seq, now, ev)
        if self.state == "handshake":
            if now - self._hello_at >= self.cfg.handshake_timeout_s and self.state == "handshake":
                if self._hello_tries >= self.cfg.handshake_tries:
                    self._lost(now, f"no INFO answer to {self._hello_tries} HELLOs on {self.cfg.port} "
                                    f"(is it the tendon board? right baud rate {self.cfg.baud}?)", ev)
                else:
                    self._hello(now, ev)
            return ev
        if self.state != "connected":
            return ev
        if now - self.telemetry_time > self.cfg.telemetry_timeout_s:
            self._lost(now, f"no telemetry for {now - self.telemetry_time:.2f} s "
                            f"(timeout {self.cfg.telemetry_timeout_s:g} s): board hung or unplugged", ev)
            return ev
        if np.any(self.sent != 0) and (self.stopped or now - self.cmd_time > self.cfg.command_timeout_s):
            if not self.stopped:
                self.counters["stale_stops"] += 1
                ev.append((WARN, f"command stream stale (none for {now - self.cmd_time:.2f} s): motors stopped"))
            self._send_stop(now, ev)
        elif now - self._last_sent >= self.cfg.keepalive_s:
            self._send(wire.Heartbeat(), now, ev)
        return ev

    def command(self, v_mm_s, now: float) -> list[tuple[int, str]]:
        """A new command (mm/s per logical channel); :class:`InvalidInputError` if malformed."""
        v = self.channels.check_command(v_mm_s)
        ev: list[tuple[int, str]] = []
        if self.stopped:
            self.counters["ignored_stopped"] += 1
            return ev
        self.cmd, self.cmd_time = v, now
        self.counters["commands"] += 1
        if self.connected:
            self._apply(now, ev)
        return ev

    def stop(self, now: float) -> list[tuple[int, str]]:
        """Brake now and ignore commands until :meth:`resume` (works whatever the controller does)."""
        ev: list[tuple[int, str]] = []
        self.stopped = True
        self.cmd = np.zeros(self.channels.n)
        if self.connected:
            self._send_stop(now, ev)
        return ev

    def resume(self, now: float) -> None:
        self.stopped = False

    def close(self) -> None:
        if self.port is not None:
            try:
                if self.connected:
                    self.port.write(wire.encode_frame(wire.Stop(), self._next_seq()))
            except self._errors:
                pass
            try:
                self.port.close()
            except self._errors:
                pass
        self.port = None
        self.state = "disconnected"

    # ------------------------------------------------------------------------ internals
    def _next_seq(self) -> int:
        self._seq = self._seq % 255 + 1   # 1..255; 0 means "unknown" in ERROR replies
        return self._seq

    def _send(self, msg, now: float, ev) -> Optional[int]:
        seq = self._next_seq()
        frame = wire.encode_frame(msg, seq)
        try:
            self.port.write(frame)
        except self._errors as exc:
            self._lost(now, f"write failed ({_one_line(exc)}): device unplugged or emulator stopped", ev)
            return None
        self.counters["frames_sent"] += 1
        self.counters["bytes_sent"] += len(frame)
        self._last_sent = now
        return seq

    def _send_stop(self, now: float, ev) -> None:
        if self._send(wire.Stop(), now, ev) is not None:
            self.sent = np.zeros(self.channels.n)

    def _apply(self, now: float, ev) -> None:
        """Send the current command through the limits (and the staleness rule)."""
        if self.telemetry is None:
            allowed, refused = np.zeros(self.channels.n), self.cmd != 0
        else:
            allowed, refused = self.channels.limit(self.cmd, self.lengths_mm, self.velocities_mm_s)
        new = refused & ~self.refused
        # Before the first telemetry the refusal is silent: the first telemetry re-applies the command.
        if self.telemetry is not None and np.any(new):
            self.counters["refused"] += int(np.count_nonzero(new))
            names = ", ".join(str(i) for i in np.flatnonzero(new))
            ev.append((WARN, f"refused command on channel(s) {names}: would pass the software limits "
                             f"{list(self.channels.min_mm)}..{list(self.channels.max_mm)} mm"))
        self.refused = refused
        if self.telemetry is not None and self.telemetry.faults & wire.FAULT_WATCHDOG and np.any(allowed != 0):
            self._send(wire.ClearFaults(wire.FAULT_WATCHDOG), now, ev)
            self.counters["watchdog_clears"] += 1
            ev.append((WARN, "board watchdog had tripped (host silent too long); fault cleared for the new command"))
        if not self.connected:
            return
        seq = self._send(wire.SetVelocity(self.channels.to_counts_per_s(allowed, self.info.counts_per_mm)), now, ev)
        if seq is not None:
            self.sent = allowed
            self._sent_at[seq] = now
            if len(self._sent_at) > 64:
                for k in list(self._sent_at)[:-64]:
                    del self._sent_at[k]

    def _try_open(self, now: float, ev) -> None:
        try:
            self.port = self._opener(self.cfg.port, self.cfg.baud)
        except self._errors as exc:
            reason = f"cannot open {self.cfg.port}: {_one_line(exc)}"
            if "busy" in reason.lower() or "lock" in reason.lower():
                reason += " (another program holds the port)"
            self._schedule_retry(now, reason, ev)
            return
        try:
            self.port.reset_input_buffer()
        except (AttributeError, *self._errors):
            pass
        self.state = "handshake"
        self._hello_tries = 0
        self.info = None
        self.telemetry = None
        self.lengths_mm = self.velocities_mm_s = None
        self._hello(now, ev)

    def _hello(self, now: float, ev) -> None:
        self._hello_tries += 1
        self._hello_at = now
        self._send(wire.Hello(), now, ev)

    def _schedule_retry(self, now: float, reason: str, ev) -> None:
        if reason != self.reason:
            ev.append((ERROR, f"{reason}; retrying with back-off up to every {self.cfg.retry_max_s:g} s"))
        self.reason = reason
        self._retry_at = now + self._retry_delay
        self._retry_delay = min(self._retry_delay * 2, self.cfg.retry_max_s)

    def _lost(self, now: float, reason: str, ev) -> None:
        if self.port is not None:
            try:
                self.port.close()
            except self._errors:
                pass
        self.port = None
        was = self.state
        self.state = "disconnected"
        self.sent = np.zeros(self.channels.n)
        self.refused = np.zeros(self.channels.n, dtype=bool)
        self._retry_delay = self.cfg.retry_min_s
        if was == "connected":
            self.counters["reconnects"] += 1
        self.reason = reason
        ev.append((ERROR, f"tendon board link lost: {reason}; reconnecting"))
        self._retry_at = now + self._retry_delay

    def _on_message(self, msg, seq: int, now: float, ev) -> None:
        if isinstance(msg, wire.Info):
            if self.state != "handshake":
                return
            if msg.version != wire.PROTOCOL_VERSION or msg.n_channels != self.channels.n:
                self._lost(now, f"board speaks protocol {msg.version} with {msg.n_channels} channels; this "
                                f"driver needs protocol {wire.PROTOCOL_VERSION} with {self.channels.n}", ev)
                return
            self.info = msg
            self.state = "connected"
            self.reason = ""
            self._retry_delay = self.cfg.retry_min_s
            self.telemetry_time = now   # the telemetry timeout runs from here
            ev.append((OK, f"connected to tendon board on {self.cfg.port}: firmware {msg.firmware}, "
                           f"{msg.n_channels} channels, {msg.counts_per_mm:g} counts/mm, "
                           f"watchdog {msg.watchdog_ms} ms"))
            self._send(wire.ClearFaults(0xFFFF), now, ev)
            self._send(wire.SetTelemetry(self.cfg.telemetry_period_ms), now, ev)
            self._send_stop(now, ev)
        elif isinstance(msg, wire.Telemetry):
            if self.info is None or len(msg.positions) != self.channels.n:
                return
            first = self.telemetry is None
            if first:
                self._offsets.clear()
            self._offsets.append(now - msg.time_ms / 1000.0)
            self.telemetry, self.telemetry_time = msg, now
            self.telemetry_count += 1
            self._rate_window.append(now)
            cpm = self.info.counts_per_mm
            self.lengths_mm = self.channels.lengths_mm(msg.positions, cpm)
            self.velocities_mm_s = self.channels.velocities_mm_s(msg.velocities, cpm)
            s = msg.last_cmd_seq
            if s in self._sent_at and s != self._rtt_seen:
                self.rtt_s.append(now - self._sent_at.pop(s))
                self._rtt_seen = s
            # Re-check the standing command against the new state (limits, first telemetry).
            if self.connected and not self.stopped and (first or np.any(self.cmd != 0)):
                allowed, _ = self.channels.limit(self.cmd, self.lengths_mm, self.velocities_mm_s)
                if first or np.any(allowed != self.sent):
                    if now - self.cmd_time <= self.cfg.command_timeout_s:
                        self._apply(now, ev)
        elif isinstance(msg, wire.Error):
            self.counters["device_errors"] += 1
            self.device_error = f"{msg.name} (type 0x{msg.offending_type:02x}, seq {seq})"
            ev.append((WARN, f"board refused a frame: {self.device_error}"))

    def sample_time(self) -> float:
        """Host time (same clock as ``now``) at which the newest telemetry was sampled on the board.

        Board clock + the smallest arrival − board-time offset of the last 250 frames: the least
        delayed frame bounds the transfer delay, so this removes the serial and polling latency
        (and follows a slow drift of the board's crystal)."""
        if self.telemetry is None:
            return -math.inf
        return self.telemetry.time_ms / 1000.0 + min(self._offsets)

    # ------------------------------------------------------------------------ reporting
    def telemetry_rate_hz(self, now: float) -> float:
        w = [t for t in self._rate_window if now - t <= 1.0]
        return (len(w) - 1) / (w[-1] - w[0]) if len(w) >= 2 and w[-1] > w[0] else 0.0

    def diagnostics(self, now: float) -> tuple[int, str, dict]:
        """``(level, message, key → value strings)`` for /diagnostics."""
        age = now - self.telemetry_time
        t = self.telemetry
        vals = {"port": self.cfg.port, "connection": self.state,
                "last_telemetry_age_s": f"{age:.3f}" if math.isfinite(age) else "never",
                "telemetry_rate_hz": f"{self.telemetry_rate_hz(now):.1f}",
                "crc_errors": str(self.crc_errors),
                "frame_errors": ", ".join(f"{k}={v}" for k, v in self.decoder.errors.items() if v) or "none",
                "device_rx_errors": str(t.rx_errors) if t else "n/a",
                "faults": (",".join(wire.bit_names(t.faults, wire.FAULT_NAMES)) or "none") if t else "n/a",
                "status": (",".join(wire.bit_names(t.status, wire.STATUS_NAMES)) or "none") if t else "n/a",
                "firmware": self.info.firmware if self.info else "n/a",
                "stopped": str(self.stopped).lower(),
                "refused_channels": ",".join(str(i) for i in np.flatnonzero(self.refused)) or "none"}
        if self.rtt_s:
            r = np.asarray(self.rtt_s)
            vals["command_rtt_median_ms"] = f"{1000 * np.median(r):.2f}"
            vals["command_rtt_p99_ms"] = f"{1000 * np.percentile(r, 99):.2f}"
        vals.update({k: str(v) for k, v in self.counters.items()})
        if self.state == "disconnected":
            return ERROR, f"not connected: {self.reason}", vals
        if self.state == "handshake":
            return WARN, f"handshake with {self.cfg.port} (HELLO {self._hello_tries})", vals
        if age > self.cfg.telemetry_timeout_s:
            # The age is in the values: a message that changed every call would be re-sent every time.
            return ERROR, f"no telemetry for more than {self.cfg.telemetry_timeout_s:g} s", vals
        if t is not None and t.faults & wire.FAULT_WATCHDOG:
            return WARN, "board watchdog tripped: motors stopped until the next command", vals
        if self.stopped:
            return WARN, "stopped by the stop service: commands ignored until resume", vals
        if self.counters["commands"] and now - self.cmd_time > self.cfg.command_timeout_s:
            # The controller that commanded went silent (died, hung): a holding servo still sends zeros.
            return WARN, f"no command for more than {self.cfg.command_timeout_s:g} s: controller silent", vals
        if np.any(self.refused):
            return WARN, "command refused at a software limit", vals
        return OK, "connected", vals


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


__all__ = ["LinkConfig", "TendonLink", "serial_opener", "OK", "WARN", "ERROR", "STALE", "InvalidInputError"]
