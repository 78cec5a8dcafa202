"""The tendon wire protocol: the spec's worked examples byte for byte, round trips, and a receiver
that rejects and counts corrupted, truncated, garbage-ridden and wrong-CRC frames and resynchronises."""
import pathlib
import re
import struct

import pytest
from hypothesis import given, strategies as st

from origami_arm_vs.driver import wire
from origami_arm_vs.errors import ProtocolError

SPEC = pathlib.Path(__file__).resolve().parents[1] / "msg_defs" / "tendon_wire_protocol.md"


def spec_examples():
    blocks = re.findall(r"```wire-example\n(.*?)```", SPEC.read_text(), re.S)
    out = []
    for b in blocks:
        fields = dict(line.split(": ", 1) for line in b.strip().splitlines())
        name, *args = fields["message"].split()
        kwargs = {}
        for a in args:
            k, v = a.split("=")
            kwargs[k] = tuple(int(x) for x in v.split(",")) if "," in v else int(v)
        out.append((name, kwargs, int(fields["seq"]), bytes.fromhex(fields["frame"]), bytes.fromhex(fields["wire"])))
    return out


EXAMPLES = spec_examples()


def test_the_spec_has_an_example_of_every_message_type():
    assert {getattr(wire, name).TYPE for name, *_ in EXAMPLES} == set(wire.MESSAGES)


@pytest.mark.parametrize("name,kwargs,seq,frame,wire_bytes", EXAMPLES, ids=[e[0] for e in EXAMPLES])
def test_spec_worked_example_byte_for_byte(name, kwargs, seq, frame, wire_bytes):
    msg = getattr(wire, name)(**kwargs)
    assert wire.encode_frame(msg, seq) == wire_bytes
    assert wire.cobs_decode(wire_bytes[1:-1]) == frame
    assert wire.crc16(frame[:-2]) == struct.unpack("<H", frame[-2:])[0]
    assert wire.decode_frame(wire_bytes) == (msg, seq)
    dec = wire.FrameDecoder()
    assert dec.feed(wire_bytes) == [(msg, seq)] and dec.error_count == 0


def test_worked_examples_obey_the_specs_own_rules():
    """Each example is consistent with §4 and §5, not only with the encoder: TELEMETRY's status
    bits follow from its positions (against the INFO example's hard stops), velocities and faults;
    counts fit the INFO example's channel count and speed limit."""
    by_name = {}
    for name, kwargs, seq, frame, _ in EXAMPLES:
        by_name.setdefault(name, []).append(getattr(wire, name)(**kwargs))
        assert frame[1] == seq and wire.crc16(frame[:-2]) == int.from_bytes(frame[-2:], "little")
    (info,) = by_name["Info"]
    for tel in by_name["Telemetry"]:
        assert len(tel.positions) == len(tel.velocities) == info.n_channels
        assert all(info.min_counts <= p <= info.max_counts for p in tel.positions)
        want = 0 if tel.faults & wire.BLOCKING_FAULTS else wire.STATUS_ENABLED
        want |= wire.STATUS_MOVING if any(tel.velocities) else 0
        want |= wire.STATUS_AT_MIN if any(p <= info.min_counts for p in tel.positions) else 0
        want |= wire.STATUS_AT_MAX if any(p >= info.max_counts for p in tel.positions) else 0
        assert tel.status & ~wire.STATUS_SATURATED == want, f"status {tel.status:#04x}, rules give {want:#04x}"
    for sv in by_name["SetVelocity"]:
        assert len(sv.counts_per_s) == info.n_channels
        assert all(abs(v) <= info.max_speed_counts_s for v in sv.counts_per_s)
    for err in by_name["Error"]:
        assert err.offending_type in wire.HOST_TO_DEVICE or err.offending_type == 0

def test_crc_check_value_and_cobs_reference_vectors():
    assert wire.crc16(b"123456789") == 0x29B1          # CRC-16/CCITT-FALSE check value
    # Vectors from the COBS paper / Wikipedia.
    assert wire.cobs_encode(b"\x00") == b"\x01\x01"
    assert wire.cobs_encode(b"\x00\x00") == b"\x01\x01\x01"
    assert wire.cobs_encode(b"\x11\x22\x00\x33") == b"\x03\x11\x22\x02\x33"
    assert wire.cobs_encode(b"\x11\x00\x00\x00") == b"\x02\x11\x01\x01\x01"
    assert wire.cobs_encode(bytes(range(1, 255))) == b"\xff" + bytes(range(1, 255)) + b"\x01"


@given(st.binary(max_size=600))
def test_cobs_round_trip_and_no_zero(data):
    enc = wire.cobs_encode(data)
    assert 0 not in enc
    assert wire.cobs_decode(enc) == data


i32 = st.integers(-2**31, 2**31 - 1)
u8, u16, u32 = st.integers(0, 255), st.integers(0, 2**16 - 1), st.integers(0, 2**32 - 1)
MESSAGES = st.one_of(
    st.builds(wire.Hello, u8),
    st.builds(wire.SetVelocity, st.lists(i32, min_size=1, max_size=wire.MAX_CHANNELS).map(tuple)),
    st.just(wire.Stop()), st.just(wire.Heartbeat()),
    st.builds(wire.ClearFaults, u16), st.builds(wire.SetTelemetry, u16),
    st.builds(wire.Info, u8, u8, u8, u8, st.integers(1, wire.MAX_CHANNELS), u16, st.integers(1, 2**32 - 1), u32,
              i32, i32),
    st.integers(1, wire.MAX_CHANNELS).flatmap(lambda n: st.builds(
        wire.Telemetry, u32, u8, u8, u16, u16, st.lists(i32, min_size=n, max_size=n).map(tuple),
        st.lists(i32, min_size=n, max_size=n).map(tuple))),
    st.builds(wire.Ack, u8), st.builds(wire.Error, u8, u8))


@given(st.lists(st.tuples(MESSAGES, u8), min_size=1, max_size=8), st.integers(1, 7))
def test_round_trip_any_messages_in_any_chunking(msgs, chunk):
    stream = b"".join(wire.encode_frame(m, s) for m, s in msgs)
    dec = wire.FrameDecoder()
    got = []
    for i in range(0, len(stream), chunk):
        got += dec.feed(stream[i:i + chunk])
    assert got == msgs and dec.error_count == 0


GOOD = [(wire.SetVelocity((100, -200, 0, 5)), 9), (wire.Telemetry(1, 2, 3, 0, 0, (1, 2, 3, 4), (5, 6, 7, 8)), 10),
        (wire.Heartbeat(), 11)]


def frames():
    return [wire.encode_frame(m, s) for m, s in GOOD]


def test_wrong_crc_is_rejected_counted_and_the_next_frame_decodes():
    a, b, c = frames()
    bad = bytearray(wire.cobs_decode(b[1:-1]))
    bad[-1] ^= 0x01                                   # CRC off by one bit, stuffing intact
    dec = wire.FrameDecoder()
    got = dec.feed(a + b"\x00" + wire.cobs_encode(bytes(bad)) + b"\x00" + c)
    assert got == [GOOD[0], GOOD[2]]
    assert dec.errors["crc"] == 1 and dec.error_count == 1


def test_truncated_frame_is_rejected_counted_and_the_next_frame_decodes():
    a, b, c = frames()
    dec = wire.FrameDecoder()
    got = dec.feed(a + b[: len(b) // 2] + c)          # b cut short; c's leading 00 ends it
    assert got == [GOOD[0], GOOD[2]]
    assert dec.error_count == 1


def test_garbage_between_frames_is_counted_and_skipped():
    a, b, c = frames()
    dec = wire.FrameDecoder()
    got = dec.feed(a + b"\x13\x37\xde\xad\xbe\xef" + b + b"\xff" * 20 + c)
    assert got == GOOD
    assert dec.error_count == 2


def test_overlong_garbage_is_one_overflow_error():
    stream = b"\x55" * 1000 + frames()[0]
    for chunk in (len(stream), 7):
        dec = wire.FrameDecoder()
        got = []
        for i in range(0, len(stream), chunk):
            got += dec.feed(stream[i:i + chunk])
        assert got == [GOOD[0]] and dec.errors["overflow"] == 1 and dec.error_count == 1


def test_known_type_with_wrong_payload_and_unknown_type_are_named():
    dec = wire.FrameDecoder()
    body = bytes((wire.Stop.TYPE, 4, 0x99))           # STOP carries no payload
    unknown = bytes((0x42, 5))
    for b in (body, unknown):
        dec.feed(b"\x00" + wire.cobs_encode(b + struct.pack("<H", wire.crc16(b))) + b"\x00")
    assert dec.errors["bad_payload"] == 1 and dec.errors["unknown_type"] == 1
    with pytest.raises(ProtocolError):
        wire.decode_frame(b"\x00\x03\x01\x02\x00")


@given(st.lists(st.tuples(MESSAGES, u8), min_size=2, max_size=6), st.data())
def test_any_single_corrupted_byte_costs_at_most_that_frame(msgs, data):
    encoded = [wire.encode_frame(m, s) for m, s in msgs]
    k = data.draw(st.integers(0, len(encoded) - 1))
    f = bytearray(encoded[k])
    i = data.draw(st.integers(1, len(f) - 2))         # a byte inside the frame
    f[i] ^= data.draw(st.integers(1, 255))
    dec = wire.FrameDecoder()
    got = dec.feed(b"".join(encoded[:k]) + bytes(f) + b"".join(encoded[k + 1:]))
    others = msgs[:k] + msgs[k + 1:]
    # Every other frame survives; the corrupted one is dropped and counted (or, with a flipped byte
    # that became a delimiter, split into pieces that are all dropped and counted).
    assert [g for g in got if g != msgs[k]] == [m for m in others if m != msgs[k]]
    assert msgs[k] not in got or others.count(msgs[k]) >= 1
    assert dec.error_count >= 1


@pytest.mark.parametrize("n", [6, 10])
def test_six_and_ten_channel_frames_round_trip_within_the_frame_limit(n):
    """2 channels per module: 3 and 5 modules. TELEMETRY is the longest frame (15 + 8 n bytes)."""
    msgs = [(wire.SetVelocity(tuple(range(-n, 0))), 1),
            (wire.Telemetry(7, 2, 1, 0, 0, tuple(range(n)), tuple(range(n, 2 * n))), 2),
            (wire.Info(1, 1, 0, 0, n, 200, 100000, 1200, 0, 12000), 3)]
    dec = wire.FrameDecoder()
    stream = b"".join(wire.encode_frame(m, s) for m, s in msgs)
    assert dec.feed(stream) == msgs and dec.error_count == 0
    assert len(wire.encode_frame(msgs[1][0], 2)) - 2 <= wire.MAX_FRAME + 1   # + the COBS overhead byte


def test_eleven_channels_do_not_fit_a_frame():
    with pytest.raises(ProtocolError):
        wire.encode_frame(wire.Telemetry(7, 2, 1, 0, 0, (0,) * 11, (0,) * 11), 2)
