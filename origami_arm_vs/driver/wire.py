"""The tendon actuator wire protocol (msg_defs/tendon_wire_protocol.md): framing and messages.

Used by both ends — the host driver (:mod:`serial_link`) and the device model (:mod:`emulator`) —
so the two cannot disagree. No I/O, no clock, no ROS here.

Framing: ``00 | COBS(type u8, seq u8, payload, CRC-16/CCITT-FALSE little-endian) | 00``. The
leading delimiter ends whatever garbage or truncated frame came before, so a receiver is back in
step at the next frame. All multi-byte fields are little-endian, positions in encoder counts,
velocities in counts/s, times in ms.

:class:`FrameDecoder` is the streaming receiver: feed it bytes as they arrive, it returns the
decoded messages and counts every rejected frame by reason (:attr:`FrameDecoder.errors`).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import ClassVar, Union

from origami_arm_vs.errors import ProtocolError

PROTOCOL_VERSION = 1
DELIMITER = 0x00
#: Largest decoded frame (type + seq + payload + CRC) either side may send; longer is garbage.
MAX_FRAME = 96
#: Largest number of channels a frame can carry within MAX_FRAME: TELEMETRY, the longest, is
#: 15 + 8·n bytes (type, seq, 11-byte head, two int32 per channel, CRC), 95 for 10 channels (5 modules).
MAX_CHANNELS = 10

# Status bits (TELEMETRY.status): the device's state now.
STATUS_ENABLED = 0x01      #: SET_VELOCITY is accepted (no blocking fault latched)
STATUS_MOVING = 0x02       #: some motor's velocity is not 0
STATUS_AT_MIN = 0x04       #: some motor rests on its lower hard stop
STATUS_AT_MAX = 0x08       #: some motor rests on its upper hard stop
STATUS_SATURATED = 0x10    #: the last SET_VELOCITY was clipped to max speed

# Fault bits (TELEMETRY.faults): latched until CLEAR_FAULTS clears them.
FAULT_WATCHDOG = 0x0001    #: no valid host frame for watchdog_ms: motors braked; blocks SET_VELOCITY
FAULT_HARD_LIMIT = 0x0002  #: a motor ran into a hard stop (informative)
FAULT_POWER_ON = 0x0080    #: set at boot: tells a host the device (re)started (informative)
BLOCKING_FAULTS = FAULT_WATCHDOG
FAULT_NAMES = {FAULT_WATCHDOG: "watchdog", FAULT_HARD_LIMIT: "hard_limit", FAULT_POWER_ON: "power_on"}
STATUS_NAMES = {STATUS_ENABLED: "enabled", STATUS_MOVING: "moving", STATUS_AT_MIN: "at_min",
                STATUS_AT_MAX: "at_max", STATUS_SATURATED: "saturated"}

# Error codes (ERROR.code).
ERR_BAD_FRAME = 1      #: COBS or CRC failure (seq and type unknown: both 0)
ERR_UNKNOWN_TYPE = 2
ERR_BAD_LENGTH = 3     #: payload length does not fit the type (or the channel count)
ERR_BAD_VERSION = 4    #: HELLO with a protocol version the device does not speak
ERR_FAULT_LATCHED = 5  #: SET_VELOCITY refused: a blocking fault is latched (CLEAR_FAULTS first)
ERR_BAD_VALUE = 6      #: a field out of its range (e.g. telemetry period)
ERROR_NAMES = {ERR_BAD_FRAME: "bad_frame", ERR_UNKNOWN_TYPE: "unknown_type", ERR_BAD_LENGTH: "bad_length",
               ERR_BAD_VERSION: "bad_version", ERR_FAULT_LATCHED: "fault_latched", ERR_BAD_VALUE: "bad_value"}

#: SET_TELEMETRY period range (ms); 0 switches telemetry off.
TELEMETRY_PERIOD_MS = (5, 1000)


def bit_names(bits: int, names: dict) -> list[str]:
    return [n for b, n in names.items() if bits & b] + ([f"0x{bits & ~sum(names):x}"] if bits & ~sum(names) else [])


# ------------------------------------------------------------------------------- CRC and COBS
def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor ("123456789" → 0x29B1)."""
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: the output has no 0x00 byte."""
    out = bytearray()
    block = bytearray()
    for b in data:
        if b == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(b)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of :func:`cobs_encode`; :class:`ProtocolError` on a malformed block."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise ProtocolError("COBS: 0x00 inside a frame")
        end = i + code
        if end > n:
            raise ProtocolError("COBS: block runs past the end of the frame (truncated)")
        block = data[i + 1:end]
        if 0 in block:
            raise ProtocolError("COBS: 0x00 inside a frame")
        out += block
        i = end
        if code != 255 and i < n:
            out.append(0)
    return bytes(out)


# ----------------------------------------------------------------------------------- messages
@dataclass(frozen=True)
class Hello:
    """Host → device: start of a session; the device answers INFO (or ERROR bad_version)."""
    TYPE: ClassVar[int] = 0x01
    version: int = PROTOCOL_VERSION

    def pack(self) -> bytes:
        return struct.pack("<B", self.version)

    @classmethod
    def unpack(cls, p: bytes) -> "Hello":
        _need(cls, p, 1)
        return cls(p[0])


@dataclass(frozen=True)
class SetVelocity:
    """Host → device: target velocity of every channel (counts/s, int32 each). Feeds the watchdog."""
    TYPE: ClassVar[int] = 0x02
    counts_per_s: tuple[int, ...] = ()

    def pack(self) -> bytes:
        return struct.pack(f"<{len(self.counts_per_s)}i", *self.counts_per_s)

    @classmethod
    def unpack(cls, p: bytes) -> "SetVelocity":
        if len(p) % 4 or not 1 <= len(p) // 4 <= MAX_CHANNELS:
            raise ProtocolError(f"SET_VELOCITY: payload of {len(p)} bytes is not 1..{MAX_CHANNELS} int32")
        return cls(struct.unpack(f"<{len(p) // 4}i", p))


@dataclass(frozen=True)
class Stop:
    """Host → device: brake every motor now (velocity 0 at the next control tick), targets 0. ACKed."""
    TYPE: ClassVar[int] = 0x03

    def pack(self) -> bytes:
        return b""

    @classmethod
    def unpack(cls, p: bytes) -> "Stop":
        _need(cls, p, 0)
        return cls()


@dataclass(frozen=True)
class Heartbeat:
    """Host → device: "still here"; feeds the watchdog, no reply."""
    TYPE: ClassVar[int] = 0x04

    def pack(self) -> bytes:
        return b""

    @classmethod
    def unpack(cls, p: bytes) -> "Heartbeat":
        _need(cls, p, 0)
        return cls()


@dataclass(frozen=True)
class ClearFaults:
    """Host → device: clear the latched fault bits in ``mask``. ACKed."""
    TYPE: ClassVar[int] = 0x05
    mask: int = 0xFFFF

    def pack(self) -> bytes:
        return struct.pack("<H", self.mask)

    @classmethod
    def unpack(cls, p: bytes) -> "ClearFaults":
        _need(cls, p, 2)
        return cls(*struct.unpack("<H", p))


@dataclass(frozen=True)
class SetTelemetry:
    """Host → device: telemetry period (ms), 0 = off, else 5..1000. ACKed (ERROR bad_value outside)."""
    TYPE: ClassVar[int] = 0x06
    period_ms: int = 20

    def pack(self) -> bytes:
        return struct.pack("<H", self.period_ms)

    @classmethod
    def unpack(cls, p: bytes) -> "SetTelemetry":
        _need(cls, p, 2)
        return cls(*struct.unpack("<H", p))


@dataclass(frozen=True)
class Info:
    """Device → host, the answer to HELLO."""
    TYPE: ClassVar[int] = 0x81
    _FMT: ClassVar[str] = "<BBBBBHIIii"
    version: int = PROTOCOL_VERSION
    fw_major: int = 0
    fw_minor: int = 0
    fw_patch: int = 0
    n_channels: int = 4
    watchdog_ms: int = 200
    counts_per_mm_x1000: int = 100_000   #: encoder counts per 1000 mm of tendon travel
    max_speed_counts_s: int = 1200
    min_counts: int = 0                  #: lower hard stop (counts)
    max_counts: int = 12_000             #: upper hard stop (counts)

    @property
    def counts_per_mm(self) -> float:
        return self.counts_per_mm_x1000 / 1000.0

    @property
    def firmware(self) -> str:
        return f"{self.fw_major}.{self.fw_minor}.{self.fw_patch}"

    def pack(self) -> bytes:
        return struct.pack(self._FMT, self.version, self.fw_major, self.fw_minor, self.fw_patch,
                           self.n_channels, self.watchdog_ms, self.counts_per_mm_x1000,
                           self.max_speed_counts_s, self.min_counts, self.max_counts)

    @classmethod
    def unpack(cls, p: bytes) -> "Info":
        _need(cls, p, struct.calcsize(cls._FMT))
        m = cls(*struct.unpack(cls._FMT, p))
        if not 1 <= m.n_channels <= MAX_CHANNELS or m.counts_per_mm_x1000 == 0:
            raise ProtocolError(f"INFO: {m.n_channels} channels, {m.counts_per_mm_x1000} counts/1000 mm make no sense")
        return m


@dataclass(frozen=True)
class Telemetry:
    """Device → host, every telemetry period: state of all channels."""
    TYPE: ClassVar[int] = 0x82
    _HEAD: ClassVar[str] = "<IBBHHB"
    time_ms: int = 0           #: device clock (ms, wraps at 2**32)
    last_cmd_seq: int = 0      #: seq of the last SET_VELOCITY applied
    status: int = 0
    faults: int = 0
    rx_errors: int = 0         #: frames the device rejected since boot (saturates at 65535)
    positions: tuple[int, ...] = ()   #: counts
    velocities: tuple[int, ...] = ()  #: counts/s

    def pack(self) -> bytes:
        n = len(self.positions)
        if len(self.velocities) != n:
            raise ProtocolError("TELEMETRY: as many velocities as positions")
        return struct.pack(self._HEAD + f"{n}i{n}i", self.time_ms, self.last_cmd_seq, self.status,
                           self.faults, self.rx_errors, n, *self.positions, *self.velocities)

    @classmethod
    def unpack(cls, p: bytes) -> "Telemetry":
        h = struct.calcsize(cls._HEAD)
        if len(p) < h:
            raise ProtocolError(f"TELEMETRY: {len(p)} bytes, need at least {h}")
        t, seq, status, faults, rx, n = struct.unpack(cls._HEAD, p[:h])
        if not 1 <= n <= MAX_CHANNELS or len(p) != h + 8 * n:
            raise ProtocolError(f"TELEMETRY: {len(p)} bytes do not hold {n} channels")
        vals = struct.unpack(f"<{2 * n}i", p[h:])
        return cls(t, seq, status, faults, rx, vals[:n], vals[n:])


@dataclass(frozen=True)
class Ack:
    """Device → host: the frame with this seq and type was applied."""
    TYPE: ClassVar[int] = 0x83
    acked_type: int = 0

    def pack(self) -> bytes:
        return struct.pack("<B", self.acked_type)

    @classmethod
    def unpack(cls, p: bytes) -> "Ack":
        _need(cls, p, 1)
        return cls(p[0])


@dataclass(frozen=True)
class Error:
    """Device → host: the frame with this seq (0 if unknown) was refused, and why."""
    TYPE: ClassVar[int] = 0x8F
    code: int = ERR_BAD_FRAME
    offending_type: int = 0

    def pack(self) -> bytes:
        return struct.pack("<BB", self.code, self.offending_type)

    @classmethod
    def unpack(cls, p: bytes) -> "Error":
        _need(cls, p, 2)
        return cls(p[0], p[1])

    @property
    def name(self) -> str:
        return ERROR_NAMES.get(self.code, f"code_{self.code}")


Message = Union[Hello, SetVelocity, Stop, Heartbeat, ClearFaults, SetTelemetry, Info, Telemetry, Ack, Error]
MESSAGES = {m.TYPE: m for m in (Hello, SetVelocity, Stop, Heartbeat, ClearFaults, SetTelemetry,
                                Info, Telemetry, Ack, Error)}
HOST_TO_DEVICE = frozenset(t for t in MESSAGES if t < 0x80)


def _need(cls, p: bytes, n: int) -> None:
    if len(p) != n:
        raise ProtocolError(f"{cls.__name__}: payload of {len(p)} bytes, need {n}")


class UnknownTypeError(ProtocolError):
    """A frame with a good CRC whose type byte names no message."""

    def __init__(self, msg_type: int, seq: int):
        super().__init__(f"unknown message type 0x{msg_type:02x}")
        self.msg_type, self.seq = msg_type, seq


class BadPayloadError(ProtocolError):
    """A frame with a good CRC and a known type whose payload does not fit it."""

    def __init__(self, msg_type: int, seq: int, why: str):
        super().__init__(why)
        self.msg_type, self.seq = msg_type, seq


# ------------------------------------------------------------------------------------ frames
def encode_frame(msg: Message, seq: int = 0) -> bytes:
    """The bytes on the wire for ``msg``: ``00 COBS(type seq payload crc16le) 00``."""
    body = bytes((msg.TYPE, seq & 0xFF)) + msg.pack()
    body += struct.pack("<H", crc16(body))
    if len(body) > MAX_FRAME:
        raise ProtocolError(f"frame of {len(body)} bytes exceeds {MAX_FRAME}")
    return b"\x00" + cobs_encode(body) + b"\x00"


def decode_body(body: bytes) -> tuple[Message, int]:
    """``(message, seq)`` from one de-stuffed frame; :class:`ProtocolError` (or a subclass) if bad."""
    if len(body) < 4:
        raise ProtocolError(f"frame of {len(body)} bytes is shorter than type + seq + CRC")
    if crc16(body[:-2]) != struct.unpack("<H", body[-2:])[0]:
        raise ProtocolError("CRC mismatch")
    msg_type, seq, payload = body[0], body[1], body[2:-2]
    cls = MESSAGES.get(msg_type)
    if cls is None:
        raise UnknownTypeError(msg_type, seq)
    try:
        return cls.unpack(payload), seq
    except (ProtocolError, struct.error) as exc:
        raise BadPayloadError(msg_type, seq, str(exc)) from None


def decode_frame(data: bytes) -> tuple[Message, int]:
    """One complete wire frame (with or without its delimiters) → ``(message, seq)``."""
    return decode_body(cobs_decode(data.strip(b"\x00")))


@dataclass
class FrameDecoder:
    """Streaming receiver: :meth:`feed` bytes, get ``(message, seq)`` pairs; bad frames are counted.

    ``errors`` counts rejected frames by reason: ``cobs`` (malformed stuffing: truncated or
    corrupted), ``crc``, ``short``, ``overflow`` (no delimiter within ``MAX_FRAME`` bytes),
    ``unknown_type``, ``bad_payload``. ``rejected`` holds the last few refusals as
    ``(reason, type, seq)`` so a device can answer with an ERROR frame.
    """

    errors: dict = field(default_factory=lambda: dict.fromkeys(
        ("cobs", "crc", "short", "overflow", "unknown_type", "bad_payload"), 0))
    frames: int = 0
    _buf: bytearray = field(default_factory=bytearray)
    _overflowing: bool = False
    rejected: list = field(default_factory=list)

    @property
    def error_count(self) -> int:
        return sum(self.errors.values())

    def feed(self, data: bytes) -> list[tuple[Message, int]]:
        out = []
        self.rejected.clear()
        for chunk, ended in _split_keep(data):
            if not self._overflowing:
                self._buf += chunk
                if len(self._buf) > 2 * MAX_FRAME:  # COBS adds < 1 %: this is no frame
                    self._reject("overflow", 0, 0)
                    self._buf.clear()
                    self._overflowing = True   # drop everything up to the next delimiter
            if not ended:
                continue
            raw, self._buf = bytes(self._buf), bytearray()
            if self._overflowing:
                self._overflowing = False
                continue
            if not raw:
                continue  # back-to-back delimiters: an empty frame is only a separator
            got = self._one(raw)
            if got is not None:
                out.append(got)
        return out

    def _one(self, raw: bytes):
        try:
            body = cobs_decode(raw)
        except ProtocolError:
            return self._reject("cobs", 0, 0)
        try:
            msg, seq = decode_body(body)
        except UnknownTypeError as exc:
            return self._reject("unknown_type", exc.msg_type, exc.seq)
        except BadPayloadError as exc:
            return self._reject("bad_payload", exc.msg_type, exc.seq)
        except ProtocolError as exc:
            return self._reject("short" if "shorter" in str(exc) else "crc", 0, 0)
        self.frames += 1
        return msg, seq

    def _reject(self, reason: str, msg_type: int, seq: int):
        self.errors[reason] += 1
        self.rejected.append((reason, msg_type, seq))
        del self.rejected[:-16]
        return None


def _split_keep(data: bytes):
    """Pieces of ``data`` cut at delimiters: ``(bytes, ended_by_delimiter)``."""
    start = 0
    while True:
        i = data.find(b"\x00", start)
        if i < 0:
            if start < len(data):
                yield data[start:], False
            return
        yield data[start:i], True
        start = i + 1
