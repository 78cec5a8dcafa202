"""Device emulator: the tendon actuator firmware (msg_defs/tendon_wire_protocol.md) on a pseudo-terminal.

:class:`Firmware` is the device model with an explicit clock (no I/O): protocol, watchdog,
telemetry schedule and :class:`Motors`. The motors are the same plant as the simulator's
actuators (:mod:`simulator`): a P velocity loop seen as a first-order lag ``τ v̇ = v_target − v``
(integrated exactly), a subtractive dead band, a speed limit and hard stops at the ends of the
travel, where a motor stops and stays while its target pushes into the stop. STOP and the watchdog
brake: velocity 0 at once.

Console script ``origami_arm_vs_emulator`` (``python -m origami_arm_vs.driver.emulator``): opens a pty
pair, prints the device path (``/dev/pts/N``) on stdout, optionally keeps a symlink to it at
``--link PATH`` (stable across restarts, like a udev name), and runs the firmware against it
in real time until SIGINT/SIGTERM. Its defaults match the simulated rig (SimConfig): 4 channels,
100 counts/mm, travel 0..120 mm (the driver maps count 0 to tendon length 80 mm), 12 mm/s, τ 0.08 s.

``--state-file PATH`` models absolute encoders: a board that loses power (here: an emulator killed
and started again) finds its tendons where they were, since unpowered spools do not move. The
positions are written there every :data:`STATE_PERIOD_S` (atomically) and at exit, and read at
start (they override ``--initial-mm``). Without it a restarted emulator starts at its initial
positions, as a board with incremental encoders would after a power cycle.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import signal
import sys
import time
import tty
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from origami_arm_vs.driver import wire
from origami_arm_vs.runtime.lifeline import watch_parent
from origami_arm_vs.errors import ConfigurationError

FW_VERSION = (1, 0, 0)
#: How often ``--state-file`` is rewritten (s): what a crash can lose is what the motors move in that
#: time (at most 12 mm/s x 0.05 s = 0.6 mm).
STATE_PERIOD_S = 0.05


@dataclass(frozen=True)
class DeviceConfig:
    """What a firmware build knows about its board. Counts, counts/s, ms, s."""

    n_channels: int = 4
    counts_per_mm: float = 100.0
    min_counts: int = 0
    max_counts: int = 12_000
    max_speed_counts_s: int = 1200
    tau_s: float = 0.08
    dead_band_counts_s: float = 0.0
    watchdog_ms: int = 200
    control_period_s: float = 0.002    #: motor control tick
    initial_counts: Optional[tuple[int, ...]] = None

    def __post_init__(self):
        if not 1 <= self.n_channels <= wire.MAX_CHANNELS:
            raise ConfigurationError(f"n_channels must be 1..{wire.MAX_CHANNELS}, got {self.n_channels}")
        if not (self.counts_per_mm > 0 and self.min_counts < self.max_counts and self.max_speed_counts_s > 0
                and self.tau_s >= 0 and self.dead_band_counts_s >= 0 and 1 <= self.watchdog_ms <= 65535
                and self.control_period_s > 0):
            raise ConfigurationError(f"inconsistent device configuration {self}")
        if self.initial_counts is not None and (
                len(self.initial_counts) != self.n_channels
                or not all(self.min_counts <= c <= self.max_counts for c in self.initial_counts)):
            raise ConfigurationError(f"initial_counts must be {self.n_channels} values in "
                                     f"[{self.min_counts}, {self.max_counts}], got {self.initial_counts}")

    def info(self) -> wire.Info:
        return wire.Info(wire.PROTOCOL_VERSION, *FW_VERSION, self.n_channels, self.watchdog_ms,
                         int(round(self.counts_per_mm * 1000)), self.max_speed_counts_s,
                         self.min_counts, self.max_counts)


class Motors:
    """First-order-lag velocity loops with dead band, speed limit and hard stops (counts, s)."""

    def __init__(self, cfg: DeviceConfig):
        self.cfg = cfg
        n = cfg.n_channels
        self.pos = (np.full(n, float(cfg.min_counts)) if cfg.initial_counts is None
                    else np.asarray(cfg.initial_counts, dtype=float))
        self.vel = np.zeros(n)
        self.target = np.zeros(n)
        self.hit_stop = False

    def set_target(self, v) -> bool:
        """Targets (counts/s) after dead band and speed limit; True when some were clipped."""
        v = np.asarray(v, dtype=float)
        db = self.cfg.dead_band_counts_s
        v = np.sign(v) * np.maximum(np.abs(v) - db, 0.0)
        vmax = self.cfg.max_speed_counts_s
        self.target = np.clip(v, -vmax, vmax)
        return bool(np.any(np.abs(v) > vmax))

    def brake(self) -> None:
        self.target = np.zeros_like(self.target)
        self.vel = np.zeros_like(self.vel)

    def advance(self, h: float) -> None:
        """One control tick of ``h`` s (exact lag solution, then the stops)."""
        lo, hi, tau = self.cfg.min_counts, self.cfg.max_counts, self.cfg.tau_s
        pinned = ((self.pos >= hi) & (self.target >= 0)) | ((self.pos <= lo) & (self.target <= 0))
        vt = np.where(pinned, 0.0, self.target)
        v0 = np.where(pinned, 0.0, self.vel)
        if tau > 0:
            decay = math.exp(-h / tau)
            vel = vt + (v0 - vt) * decay
            pos = self.pos + vt * h - (v0 - vt) * tau * math.expm1(-h / tau)
        else:
            vel, pos = vt.copy(), self.pos + vt * h
        out = (pos > hi) | (pos < lo)
        if np.any(out):
            self.hit_stop = True
        self.pos = np.clip(pos, lo, hi)
        self.vel = np.where(out, 0.0, vel)


class Firmware:
    """The device: feed it host bytes and advance its clock; it returns the bytes it sends back."""

    def __init__(self, cfg: DeviceConfig = DeviceConfig(), now: float = 0.0):
        self.cfg = cfg
        self.motors = Motors(cfg)
        self.decoder = wire.FrameDecoder()
        self.t = now
        self._t_boot = now
        self._t_motor = now
        self.last_valid = now         # the watchdog runs from boot
        self.faults = wire.FAULT_POWER_ON
        self.saturated = False
        self.telemetry_period = 0.0   # off until SET_TELEMETRY
        self._next_telemetry = math.inf
        self.last_cmd_seq = 0
        self._seq = 0
        self.commands_applied = 0
        self.watchdog_trips = 0
        self.dropped = 0              # decoded host frames that failed the type or length check

    # ------------------------------------------------------------------------- host frames
    def receive(self, data: bytes, now: float) -> bytes:
        """Process host bytes that arrived at ``now`` (after advancing to ``now``)."""
        out = bytearray(self.advance(now))
        for msg, seq in self.decoder.feed(data):
            if msg.TYPE not in wire.HOST_TO_DEVICE:
                # A board→host type is no host command, whatever its payload: the board's type
                # check fails first, so the frame is dropped and counted (spec §2).
                self.dropped += 1
                out += self._reply(wire.Error(wire.ERR_UNKNOWN_TYPE, msg.TYPE), seq)
                continue
            if isinstance(msg, wire.SetVelocity) and len(msg.counts_per_s) != self.cfg.n_channels:
                # The payload length check fails for this board's channel count: dropped and
                # counted like any frame that fails a check, and it does not feed the watchdog.
                self.dropped += 1
                out += self._reply(wire.Error(wire.ERR_BAD_LENGTH, msg.TYPE), seq)
                continue
            self.last_valid = now
            out += self._handle(msg, seq, now)
        for reason, msg_type, seq in self.decoder.rejected:
            if reason in ("unknown_type", "bad_payload") and msg_type not in wire.HOST_TO_DEVICE:
                code = wire.ERR_UNKNOWN_TYPE     # e.g. an INFO (0x81) with no payload: the type fails first
            else:
                code = {"unknown_type": wire.ERR_UNKNOWN_TYPE,
                        "bad_payload": wire.ERR_BAD_LENGTH}.get(reason, wire.ERR_BAD_FRAME)
            out += self._reply(wire.Error(code, msg_type), seq)
        return bytes(out)

    @property
    def rx_errors(self) -> int:
        """Host frames dropped since boot (TELEMETRY ``rx_errors``, saturating at 65535): those the
        frame decoder rejected plus decoded ones that failed the board's type or length check."""
        return min(self.decoder.error_count + self.dropped, 0xFFFF)

    def _handle(self, msg, seq: int, now: float) -> bytes:
        if isinstance(msg, wire.Hello):
            if msg.version != wire.PROTOCOL_VERSION:
                return self._reply(wire.Error(wire.ERR_BAD_VERSION, msg.TYPE), seq)
            return self._reply(self.cfg.info(), seq)
        if isinstance(msg, wire.SetVelocity):
            if self.faults & wire.BLOCKING_FAULTS:
                return self._reply(wire.Error(wire.ERR_FAULT_LATCHED, msg.TYPE), seq)
            self.saturated = self.motors.set_target(msg.counts_per_s)
            self.last_cmd_seq = seq
            self.commands_applied += 1
            return b""
        if isinstance(msg, wire.Stop):
            self.motors.brake()
            return self._reply(wire.Ack(msg.TYPE), seq)
        if isinstance(msg, wire.Heartbeat):
            return b""
        if isinstance(msg, wire.ClearFaults):
            self.faults &= ~msg.mask & 0xFFFF
            return self._reply(wire.Ack(msg.TYPE), seq)
        if isinstance(msg, wire.SetTelemetry):
            lo, hi = wire.TELEMETRY_PERIOD_MS
            if msg.period_ms and not lo <= msg.period_ms <= hi:
                return self._reply(wire.Error(wire.ERR_BAD_VALUE, msg.TYPE), seq)
            self.telemetry_period = msg.period_ms / 1000.0
            self._next_telemetry = now if msg.period_ms else math.inf
            return self._reply(wire.Ack(msg.TYPE), seq)
        return b""

    def _reply(self, msg, seq: int) -> bytes:
        return wire.encode_frame(msg, seq)

    # ------------------------------------------------------------------------------ clock
    def advance(self, now: float) -> bytes:
        """Run the control ticks and the telemetry schedule up to ``now``; telemetry bytes out."""
        out = bytearray()
        h = self.cfg.control_period_s
        while self._t_motor + h <= now + 1e-12:
            t = self._t_motor + h
            while self._next_telemetry <= t - 1e-12:   # telemetry falls between two ticks
                out += self._telemetry(self._next_telemetry)
                self._next_telemetry += self.telemetry_period
            self._check_watchdog(t)
            self.motors.advance(h)
            if self.motors.hit_stop:
                self.faults |= wire.FAULT_HARD_LIMIT
                self.motors.hit_stop = False
            self._t_motor = t
        while self._next_telemetry <= now + 1e-12:
            out += self._telemetry(self._next_telemetry)
            self._next_telemetry += self.telemetry_period
        self.t = max(self.t, now)
        return bytes(out)

    def _check_watchdog(self, t: float) -> None:
        if not self.faults & wire.FAULT_WATCHDOG and t - self.last_valid >= self.cfg.watchdog_ms / 1000.0:
            self.faults |= wire.FAULT_WATCHDOG
            self.motors.brake()
            self.watchdog_trips += 1

    def status(self) -> int:
        m = self.motors
        s = 0 if self.faults & wire.BLOCKING_FAULTS else wire.STATUS_ENABLED
        s |= wire.STATUS_MOVING if np.any(m.vel != 0) else 0
        s |= wire.STATUS_AT_MIN if np.any(m.pos <= self.cfg.min_counts) else 0
        s |= wire.STATUS_AT_MAX if np.any(m.pos >= self.cfg.max_counts) else 0
        s |= wire.STATUS_SATURATED if self.saturated else 0
        return s

    def telemetry(self, t: Optional[float] = None) -> wire.Telemetry:
        m = self.motors
        t = self.t if t is None else t
        return wire.Telemetry(int(round((t - self._t_boot) * 1000)) & 0xFFFFFFFF, self.last_cmd_seq,
                              self.status(), self.faults, self.rx_errors,
                              tuple(int(round(p)) for p in m.pos), tuple(int(round(v)) for v in m.vel))

    def _telemetry(self, t: float) -> bytes:
        self._seq = (self._seq + 1) & 0xFF
        return wire.encode_frame(self.telemetry(t), self._seq)


# ------------------------------------------------------------------------------- pty shell
def load_state(path: str, cfg: DeviceConfig) -> DeviceConfig:
    """``cfg`` with the motor positions saved in ``path`` (:func:`save_state`) as its initial counts;
    ``cfg`` itself when there is no such file. Raises :class:`ConfigurationError` for a file that is
    not a state of this board (other channel count, positions outside the travel, not JSON)."""
    try:
        text = open(path, encoding="utf-8").read()
    except FileNotFoundError:
        return cfg
    except OSError as exc:
        raise ConfigurationError(f"--state-file {path}: cannot be read ({exc})") from None
    try:
        counts = json.loads(text)["counts"]
        counts = tuple(int(round(float(c))) for c in counts)
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigurationError(f"--state-file {path}: not an emulator state ({exc}); delete it to start "
                                 "from the initial positions") from None
    try:
        return replace(cfg, initial_counts=counts)
    except ConfigurationError as exc:
        raise ConfigurationError(f"--state-file {path}: {exc}; it is another board's (delete it to start "
                                 "from the initial positions)") from None


def save_state(path: str, counts) -> None:
    """Write the motor positions (counts) to ``path`` atomically: a kill mid-write leaves the old file."""
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump({"counts": [float(c) for c in counts]}, fh)
    os.replace(tmp, path)


def _point_link(link: str, target: str) -> None:
    """Atomically (re)point the symlink ``link`` at ``target``."""
    tmp = f"{link}.{os.getpid()}.tmp"
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass
    os.symlink(target, tmp)
    os.replace(tmp, link)


def run(cfg: DeviceConfig, link: Optional[str] = None, duration_s: Optional[float] = None,
        out=sys.stdout, corrupt_every: int = 0, seed: int = 0, state_file: Optional[str] = None) -> int:
    """Open a pty, print its path, run the firmware in real time against its master end.

    ``corrupt_every`` N > 0 flips one random bit in every N-th chunk the board sends (a noisy
    line, for tests of the host's resynchronisation). ``state_file``: see the module docstring."""
    if state_file:
        try:
            cfg = load_state(state_file, cfg)
        except ConfigurationError as exc:
            print(f"origami_arm_vs_emulator: error: {exc}", file=sys.stderr)
            return 2
    master, slave = os.openpty()
    tty.setraw(slave)              # no echo, no CR/LF translation, before anyone opens it
    os.set_blocking(master, False)
    path = os.ttyname(slave)
    if link:
        if os.path.lexists(link) and not os.path.islink(link):
            print(f"origami_arm_vs_emulator: error: --link {link} exists and is not a symlink", file=sys.stderr)
            return 2
        _point_link(link, path)
    print(f"emulated tendon device on {path}" + (f" (link {link})" if link else ""), file=out, flush=True)
    stop = {"now": False}

    def on_signal(signum=None, frame=None):
        stop["now"] = True
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, on_signal)
    watch_parent(on_signal)   # a hil launch killed outright takes its board with it
    t0 = time.monotonic()
    fw = Firmware(cfg, now=0.0)
    pending = bytearray()
    h = cfg.control_period_s
    rng = np.random.default_rng(seed)
    chunks = 0
    saved_at = -math.inf
    try:
        while not stop["now"]:
            now = time.monotonic() - t0
            if state_file and now - saved_at >= STATE_PERIOD_S:
                save_state(state_file, fw.motors.pos)
                saved_at = now
            if duration_s is not None and now >= duration_s:
                break
            ready, _, _ = select.select([master], [], [], max(0.0, h - (now - fw._t_motor)))
            now = time.monotonic() - t0
            data = b""
            if ready:
                try:
                    data = os.read(master, 4096)
                except (BlockingIOError, InterruptedError):
                    data = b""
                except OSError:        # EIO: no slave open (cannot happen while we hold one)
                    data = b""
            chunk = fw.receive(data, now) if data else fw.advance(now)
            if chunk and corrupt_every > 0:
                chunks += 1
                if chunks % corrupt_every == 0:
                    chunk = bytearray(chunk)
                    chunk[int(rng.integers(len(chunk)))] ^= 1 << int(rng.integers(8))
            pending += chunk
            if pending:
                try:
                    n = os.write(master, pending)
                    del pending[:n]
                except BlockingIOError:
                    pass
                if len(pending) > 8192:  # nobody reads: a UART drops what it cannot send
                    pending.clear()
    finally:
        if state_file:
            save_state(state_file, fw.motors.pos)
        if link and os.path.islink(link) and os.readlink(link) == path:
            os.unlink(link)
        os.close(master)
        os.close(slave)
    return 0


def build_parser() -> argparse.ArgumentParser:
    d = DeviceConfig()
    ap = argparse.ArgumentParser(prog="origami_arm_vs_emulator",
                                 description="Emulate the tendon actuator board on a pseudo-terminal "
                                             "(protocol: msg_defs/tendon_wire_protocol.md).")
    ap.add_argument("--link", metavar="PATH", help="keep a symlink to the pty at PATH (stable device name)")
    ap.add_argument("--channels", type=int, default=d.n_channels)
    ap.add_argument("--counts-per-mm", type=float, default=d.counts_per_mm)
    ap.add_argument("--travel-mm", type=float, default=(d.max_counts - d.min_counts) / d.counts_per_mm,
                    help="hard-stop travel from count 0 (mm)")
    ap.add_argument("--initial-mm", type=float, nargs="*", metavar="MM",
                    help="initial position of each channel from its lower stop (mm; default 0)")
    ap.add_argument("--max-speed-mm-s", type=float, default=d.max_speed_counts_s / d.counts_per_mm)
    ap.add_argument("--tau-s", type=float, default=d.tau_s, help="motor lag time constant (s)")
    ap.add_argument("--dead-band-mm-s", type=float, default=0.0,
                    help="plant behaviour outside the protocol: each motor ignores this much of its target "
                         "speed (a real drive's stiction, mm/s); the spec's board holds targets exactly (default 0)")
    ap.add_argument("--watchdog-ms", type=int, default=d.watchdog_ms)
    ap.add_argument("--state-file", metavar="PATH",
                    help="keep the motor positions in PATH across restarts (absolute encoders); read at start")
    ap.add_argument("--duration-s", type=float, help="exit after this long (tests)")
    ap.add_argument("--corrupt-every", type=int, default=0, metavar="N",
                    help="flip one bit in every N-th chunk sent (noisy-line tests; 0 = off)")
    ap.add_argument("--control-period-ms", type=float, default=5.0, help="motor control tick (ms)")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    c = args.counts_per_mm
    try:
        init = None
        if args.initial_mm:
            init = tuple(int(round(x * c)) for x in args.initial_mm)
        cfg = DeviceConfig(n_channels=args.channels, counts_per_mm=c, min_counts=0,
                           max_counts=int(round(args.travel_mm * c)),
                           max_speed_counts_s=int(round(args.max_speed_mm_s * c)), tau_s=args.tau_s,
                           dead_band_counts_s=args.dead_band_mm_s * c, watchdog_ms=args.watchdog_ms,
                           initial_counts=init, control_period_s=args.control_period_ms / 1000.0)
    except ConfigurationError as exc:
        print(f"origami_arm_vs_emulator: error: {exc}", file=sys.stderr)
        return 2
    return run(cfg, link=args.link, duration_s=args.duration_s, corrupt_every=args.corrupt_every,
               state_file=args.state_file)


if __name__ == "__main__":
    raise SystemExit(main())
