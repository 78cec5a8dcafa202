"""Firmware model and host link, coupled in-process on a simulated clock (no pty, no ROS): the
board's watchdog, motors and limits, the host's staleness stop, software limits, stop latch,
back-off — and, under randomised command streams, no tendon ever leaves its software limits."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from origami_arm_vs.driver import wire
from origami_arm_vs.driver.emulator import DeviceConfig, Firmware, build_parser
from origami_arm_vs.errors import ConfigurationError, InvalidInputError
from origami_arm_vs.driver.serial_link import ERROR, OK, WARN, LinkConfig, TendonLink
from origami_arm_vs.driver.channels import ChannelMap, channel_names

CPM = 100.0


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class FakePort:
    """A zero-latency serial line to an in-process Firmware on the shared clock."""

    def __init__(self, fw: Firmware, clock: Clock):
        self.fw, self.clock, self.rx, self.closed = fw, clock, bytearray(), False

    @property
    def in_waiting(self):
        self.rx += self.fw.advance(self.clock())
        return len(self.rx)

    def read(self, n):
        self.rx += self.fw.advance(self.clock())
        out = bytes(self.rx[:n])
        del self.rx[:n]
        return out

    def write(self, b):
        self.rx += self.fw.receive(bytes(b), self.clock())

    def reset_input_buffer(self):
        self.rx.clear()

    def close(self):
        self.closed = True


def rig(channels=ChannelMap().for_channels(4), dev=DeviceConfig(), **link_kw):
    clock = Clock()
    fw = Firmware(dev)
    port = FakePort(fw, clock)
    link = TendonLink(LinkConfig(**link_kw), channels, opener=lambda p, b: port)
    return clock, fw, link


def run(clock, link, seconds, dt=0.01, command=None, period=0.1, events=None):
    """Poll every dt; send ``command(t)`` every ``period`` if given. Bounded by seconds/dt steps."""
    next_cmd = clock.t
    for _ in range(int(round(seconds / dt))):
        clock.t += dt
        ev = link.poll(clock.t)
        if command is not None and clock.t >= next_cmd - 1e-9:
            ev += link.command(command(clock.t), clock.t)
            next_cmd += period
        if events is not None:
            events += ev


# ----------------------------------------------------------------------------- firmware alone
def host(fw, msg, seq, t):
    return [m for m, _ in wire.FrameDecoder().feed(fw.receive(wire.encode_frame(msg, seq), t))]


def test_firmware_watchdog_stops_the_motors_within_T_and_latches_until_cleared():
    cfg = DeviceConfig(watchdog_ms=200, control_period_s=0.002)
    fw = Firmware(cfg)
    assert isinstance(host(fw, wire.Hello(), 1, 0.0)[0], wire.Info)
    host(fw, wire.ClearFaults(), 2, 0.001)
    assert fw.faults == 0
    t_last = 0.01
    host(fw, wire.SetVelocity((600, 600, 0, 0)), 3, t_last)
    fw.advance(t_last + 0.2 - 0.004)
    assert np.all(fw.motors.vel[:2] > 500) and fw.faults == 0         # still running before T
    fw.advance(t_last + 0.2 + cfg.control_period_s)
    assert np.all(fw.motors.vel == 0) and fw.faults & wire.FAULT_WATCHDOG  # braked by T + 1 tick
    stopped_at = fw.motors.pos.copy()
    replies = host(fw, wire.SetVelocity((600, 0, 0, 0)), 4, 0.3)
    assert replies == [wire.Error(wire.ERR_FAULT_LATCHED, wire.SetVelocity.TYPE)]
    fw.advance(0.5)
    assert np.array_equal(fw.motors.pos, stopped_at)                     # latched: no motion
    assert host(fw, wire.ClearFaults(wire.FAULT_WATCHDOG), 5, 0.5) == [wire.Ack(wire.ClearFaults.TYPE)]
    host(fw, wire.SetVelocity((600, 0, 0, 0)), 6, 0.5)
    fw.advance(0.6)
    assert fw.motors.pos[0] > stopped_at[0]


def test_firmware_motor_lag_speed_limit_and_hard_stop():
    cfg = DeviceConfig(tau_s=0.08, max_speed_counts_s=1200, max_counts=12_000, watchdog_ms=60000)
    fw = Firmware(cfg)
    host(fw, wire.SetVelocity((600, 5000, -600, 0)), 1, 0.0)
    fw.advance(0.08)
    assert fw.motors.vel[0] == pytest.approx(600 * (1 - math.exp(-1)), rel=1e-6)  # first-order lag
    fw.advance(1.0)
    assert fw.motors.vel[1] == pytest.approx(1200, rel=1e-3)                       # saturated
    assert fw.status() & wire.STATUS_SATURATED
    assert fw.motors.pos[2] == 0 and fw.motors.vel[2] == 0                        # on its lower stop
    fw.advance(12.0)
    assert fw.motors.pos[1] == 12_000 and fw.motors.vel[1] == 0                   # upper hard stop
    assert fw.faults & wire.FAULT_HARD_LIMIT and fw.status() & wire.STATUS_AT_MAX


def test_firmware_answers_errors_with_codes():
    fw = Firmware()
    assert host(fw, wire.Hello(version=9), 1, 0.0) == [wire.Error(wire.ERR_BAD_VERSION, wire.Hello.TYPE)]
    assert host(fw, wire.SetVelocity((1, 2)), 2, 0.0) == [wire.Error(wire.ERR_BAD_LENGTH, wire.SetVelocity.TYPE)]
    assert host(fw, wire.SetTelemetry(2), 3, 0.0) == [wire.Error(wire.ERR_BAD_VALUE, wire.SetTelemetry.TYPE)]
    out = wire.FrameDecoder().feed(fw.receive(b"\x00\x05\x01\x02\x03\x04\x00", 0.0))
    # Dropped so far: the 2-channel SET_VELOCITY (length check) and the bad frame.
    assert out[0][0] == wire.Error(wire.ERR_BAD_FRAME, 0) and fw.telemetry().rx_errors == 2



@pytest.mark.parametrize("n", [3, 5])
def test_firmware_drops_and_counts_a_wrong_channel_count(n):
    fw = Firmware(DeviceConfig(n_channels=4))
    before = fw.telemetry().rx_errors
    reply = host(fw, wire.SetVelocity(tuple([100] * n)), 7, 0.0)
    assert reply == [wire.Error(wire.ERR_BAD_LENGTH, wire.SetVelocity.TYPE)]
    assert fw.telemetry().rx_errors == before + 1 and fw.commands_applied == 0
    assert np.all(fw.motors.target == 0)


def test_firmware_takes_board_to_host_types_as_unknown_and_counts_them():
    fw = Firmware()
    tel = wire.Telemetry(0, 0, 0, 0, 0, (0, 0, 0, 0), (0, 0, 0, 0))
    assert host(fw, tel, 8, 0.0) == [wire.Error(wire.ERR_UNKNOWN_TYPE, wire.Telemetry.TYPE)]
    assert fw.telemetry().rx_errors == 1
    # An INFO (0x81) with an empty payload: the board's type check fails before any length check.
    body = bytes((wire.Info.TYPE, 9))
    frame = b"\x00" + wire.cobs_encode(body + wire.crc16(body).to_bytes(2, "little")) + b"\x00"
    out = [m for m, _ in wire.FrameDecoder().feed(fw.receive(frame, 0.0))]
    assert out == [wire.Error(wire.ERR_UNKNOWN_TYPE, wire.Info.TYPE)]
    assert fw.telemetry().rx_errors == 2


def test_firmware_holds_a_target_exactly_by_default():
    fw = Firmware(DeviceConfig(tau_s=0.0, watchdog_ms=60000, initial_counts=(6000,) * 4))  # mid-travel
    host(fw, wire.SetVelocity((20, -20, 0, 500)), 1, 0.0)
    fw.advance(1.0)
    assert list(fw.motors.vel) == [20, -20, 0, 500]   # no dead band unless one is configured
    assert build_parser().parse_args([]).dead_band_mm_s == 0.0   # the emulator command too

# ----------------------------------------------------------------------------- host + firmware
def test_connect_command_telemetry_and_state():
    clock, fw, link = rig()
    ev = []
    run(clock, link, 1.0, command=lambda t: [5.0, 2.5, 0.0, 0.0], events=ev)
    assert link.connected and fw.commands_applied >= 5
    assert ev[0][0] == OK and "connected" in ev[0][1]
    assert link.lengths_mm[0] == pytest.approx(80 + fw.motors.pos[0] / CPM, abs=0.2)
    assert link.lengths_mm[0] > 83 and link.velocities_mm_s[1] == pytest.approx(2.5, abs=0.1)
    assert link.telemetry_rate_hz(clock.t) == pytest.approx(50, rel=0.05)
    assert link.diagnostics(clock.t)[0] == OK


def test_gain_sign_and_zero_map_channels_to_motors():
    ch = ChannelMap(gain=(2.0, 1.0, 1.0, 1.0), sign=(1, -1, 1, 1), zero_length_mm=(80, 200, 80, 80))
    clock, fw, link = rig(channels=ch, dev=DeviceConfig(initial_counts=(0, 12_000, 0, 0)))
    run(clock, link, 1.0, command=lambda t: [3.0, 3.0, 0.0, 0.0])
    assert fw.motors.target[0] == pytest.approx(600) and fw.motors.target[1] == pytest.approx(-300)
    # channel 1 runs its motor backwards from the top: its tendon still lengthens (from 80 mm)
    assert link.lengths_mm[1] == pytest.approx(80 + (12_000 - fw.motors.pos[1]) / CPM, abs=0.1)
    assert link.lengths_mm[0] == pytest.approx(80 + fw.motors.pos[0] / (2 * CPM), abs=0.1)


def test_stale_command_stream_stops_the_motors_within_two_command_periods():
    clock, fw, link = rig()
    run(clock, link, 0.5, command=lambda t: [6.0, 6.0, 6.0, 6.0])
    assert np.all(fw.motors.vel > 500)
    t_last = link.cmd_time
    ev = []
    for _ in range(100):
        clock.t += 0.01
        ev += link.poll(clock.t)
        if np.all(fw.motors.vel == 0):
            break
    assert np.all(fw.motors.vel == 0) and clock.t - t_last <= 2 * 0.1
    assert any("stale" in text for _, text in ev) and link.counters["stale_stops"] == 1
    run(clock, link, 1.0)                      # the host keeps the board's watchdog fed meanwhile
    assert fw.faults == 0 and fw.watchdog_trips == 0
    # /diagnostics says the controller went silent, until it commands again (zeros are a command).
    level, message, _ = link.diagnostics(clock.t)
    assert level == WARN and "controller silent" in message
    run(clock, link, 0.3, command=lambda t: [0.0, 0.0, 0.0, 0.0])
    assert link.diagnostics(clock.t)[0] == OK


def test_no_command_yet_is_not_a_silent_controller():
    clock, fw, link = rig()
    run(clock, link, 1.0)
    assert link.diagnostics(clock.t)[:2] == (OK, "connected")


def test_stop_latches_while_the_controller_keeps_publishing():
    clock, fw, link = rig()
    run(clock, link, 0.5, command=lambda t: [6.0, 6.0, 0.0, 0.0])
    link.stop(clock.t)
    assert np.all(fw.motors.vel == 0)                    # braked at once
    pos = fw.motors.pos.copy()
    run(clock, link, 1.0, command=lambda t: [6.0, 6.0, 0.0, 0.0], period=0.05)
    assert np.array_equal(fw.motors.pos, pos) and link.counters["ignored_stopped"] >= 19
    assert link.diagnostics(clock.t)[0] == WARN
    link.resume(clock.t)
    run(clock, link, 0.5, command=lambda t: [6.0, 6.0, 0.0, 0.0])
    assert fw.motors.pos[0] > pos[0]


def test_software_limit_refuses_and_the_tendon_stops_inside():
    ch = ChannelMap(min_mm=(85.0,) * 4, max_mm=(100.0,) * 4)
    clock, fw, link = rig(channels=ch, dev=DeviceConfig(initial_counts=(1000, 1000, 1000, 1000)))
    ev = []
    run(clock, link, 4.0, command=lambda t: [12.0, -12.0, 1.0, 0.0], events=ev)
    L = link.lengths_mm
    # stopped inside, no earlier than the 0.3 s look-ahead at 12 mm/s (3.6 mm) asks for
    assert 96.0 < L[0] <= 100.0 and 85.0 <= L[1] < 89.0
    assert link.refused[0] and link.refused[1] and not link.refused[2]
    assert any("refused command on channel(s) 0" in text for _, text in ev)
    run(clock, link, 1.0, command=lambda t: [-5.0, 5.0, 0.0, 0.0])   # back into the range: allowed
    assert link.lengths_mm[0] < L[0] - 3 and link.lengths_mm[1] > L[1] + 3


def test_malformed_command_is_an_error_and_changes_nothing():
    clock, fw, link = rig()
    run(clock, link, 0.3)
    for bad in ([1.0, 2.0], [math.nan, 0, 0, 0], [math.inf, 0, 0, 0]):
        with pytest.raises(InvalidInputError):
            link.command(bad, clock.t)
    assert link.counters["commands"] == 0 and np.all(fw.motors.target == 0)


def test_missing_port_is_one_error_line_and_retries_with_backoff():
    attempts = []

    def opener(port, baud):
        attempts.append(clock.t)
        raise OSError(2, f"could not open port {port}: No such file or directory")
    clock = Clock()
    link = TendonLink(LinkConfig(port="/dev/nothing", retry_min_s=0.25, retry_max_s=2.0), ChannelMap().for_channels(4),
                      opener)
    ev = []
    run(clock, link, 10.0, events=ev)
    assert len(ev) == 1 and ev[0][0] == ERROR and "/dev/nothing" in ev[0][1] and "retrying" in ev[0][1]
    gaps = np.diff(attempts)
    assert gaps[0] == pytest.approx(0.25, abs=0.011) and gaps[1] == pytest.approx(0.5, abs=0.011)
    assert gaps.max() == pytest.approx(2.0, abs=0.011) and 6 <= len(attempts) <= 10
    level, msg, vals = link.diagnostics(clock.t)
    assert level == ERROR and vals["connection"] == "disconnected"


def test_silent_device_handshake_gives_up_and_retries():
    class Mute:
        in_waiting = 0

        def read(self, n):
            return b""

        def write(self, b):
            pass

        def reset_input_buffer(self):
            pass

        def close(self):
            pass
    clock = Clock()
    opens = []
    link = TendonLink(LinkConfig(), ChannelMap().for_channels(4), lambda p, b: opens.append(clock.t) or Mute())
    ev = []
    run(clock, link, 4.0, events=ev)
    assert link.state != "connected" and len(opens) >= 2
    assert any("no INFO answer to 3 HELLOs" in text for _, text in ev)


def test_a_hung_board_is_detected_by_the_telemetry_timeout():
    clock, fw, link = rig()
    run(clock, link, 0.5)
    fw.telemetry_period = 0.0
    fw._next_telemetry = math.inf               # the board stops talking
    ev = []
    run(clock, link, 0.5, events=ev)
    assert link.state != "connected" and any("no telemetry" in text for _, text in ev)


# ----------------------------------------------------------------------------- property
LIMITS = (90.0, 190.0)   # software limits well inside the hard stops 80..200 mm
POLL_S = 0.01            # the driver node's poll period (poll_rate_hz 100): limits are checked this often
CMD = st.lists(st.floats(-20.0, 20.0, allow_nan=False), min_size=4, max_size=4)


@pytest.mark.slow
@settings(max_examples=60)
@given(st.lists(st.tuples(CMD, st.integers(1, 40)), min_size=1, max_size=12),
       st.lists(st.floats(LIMITS[0], LIMITS[1]), min_size=4, max_size=4),
       st.sampled_from([0.05, 0.1]))
def test_random_command_streams_never_leave_the_software_limits(stream, start_mm, period):
    ch = ChannelMap(min_mm=(LIMITS[0],) * 4, max_mm=(LIMITS[1],) * 4)
    dev = DeviceConfig(initial_counts=tuple(int(round((x - 80.0) * CPM)) for x in start_mm),
                       dead_band_counts_s=20.0)
    clock, fw, link = rig(channels=ch, dev=dev)
    lo_seen, hi_seen = np.full(4, np.inf), np.full(4, -np.inf)
    for cmd, periods in stream:                   # each command held for 1..40 command periods
        for _ in range(periods):
            link.command(cmd, clock.t)
            for _ in range(int(round(period / POLL_S))):
                clock.t += POLL_S
                link.poll(clock.t)
                L = 80.0 + fw.motors.pos / CPM     # the true tendon lengths, not the telemetry
                lo_seen, hi_seen = np.minimum(lo_seen, L), np.maximum(hi_seen, L)
    assert np.all(lo_seen >= LIMITS[0] - 1e-9) and np.all(hi_seen <= LIMITS[1] + 1e-9), (lo_seen, hi_seen)


def test_state_is_stamped_with_the_board_sample_time_not_the_arrival():
    clock, fw, link = rig()
    run(clock, link, 0.5, dt=0.01)             # polls every 10 ms: arrivals lag samples by 0..10 ms
    sample = link.sample_time()
    assert link.telemetry_time - 0.0101 <= sample <= link.telemetry_time
    board_t = link.telemetry.time_ms / 1000.0   # the firmware booted at clock 0: board time = clock time
    assert sample == pytest.approx(board_t, abs=0.0011)


def test_one_value_for_every_channel_or_one_per_channel():
    six = ChannelMap(gain=(2.0,), min_mm=(85.0,) * 6).for_channels(6)
    assert six.n == 6 and six.gain == (2.0,) * 6 and six.min_mm == (85.0,) * 6 and six.max_mm == (200.0,) * 6
    assert ChannelMap().for_channels(4) == ChannelMap(gain=(1.0,) * 4, sign=(1,) * 4, zero_length_mm=(80.0,) * 4,
                                                      min_mm=(80.0,) * 4, max_mm=(200.0,) * 4)
    with pytest.raises(ConfigurationError, match="6 tendon channels.*channel_gain"):
        ChannelMap(gain=(1.0,) * 4).for_channels(6)            # a 2-module list on a 3-module arm
    with pytest.raises(ConfigurationError, match="channel_sign needs 1 value"):
        ChannelMap(gain=(1.0,) * 4, sign=(1, 1))               # neither one nor one per channel
    with pytest.raises(ConfigurationError, match="min_mm < max_mm"):
        ChannelMap(min_mm=(80.0, 250.0), max_mm=(200.0,))      # the one-for-all limit checked per channel


def test_channel_names_follow_the_module_order():
    assert channel_names(3) == ["m1_tendon1", "m1_tendons23", "m2_tendon1", "m2_tendons23",
                                "m3_tendon1", "m3_tendons23"]
