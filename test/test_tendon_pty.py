"""The host link and the emulator over a real pseudo-terminal with pyserial (separate processes).

Commands reach the emulator and telemetry comes back; a noisy line costs frames that are counted,
not the link; killing the emulator is detected at once and a restart on the same (symlink) path
reconnects by itself; a busy port is a clear error; the board's watchdog stops the motors within T
when the host goes silent. Prints the measured numbers (run with -s to see them)."""
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

serial = pytest.importorskip("serial")

from origami_arm_vs.driver import wire  # noqa: E402
from origami_arm_vs.driver.serial_link import ERROR, LinkConfig, TendonLink  # noqa: E402
from origami_arm_vs.driver.channels import ChannelMap  # noqa: E402

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]


class Emulator:
    def __init__(self, link: Path, *extra: str):
        self.proc = subprocess.Popen([sys.executable, "-m", "origami_arm_vs.driver.emulator", "--link", str(link),
                                      *extra],
                                     cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     env=dict(os.environ, PYTHONPATH=str(REPO)), start_new_session=True)
        ready, _, _ = select.select([self.proc.stdout], [], [], 15.0)
        line = self.proc.stdout.readline().decode() if ready else ""
        assert "emulated tendon device on /dev/pts/" in line, line
        self.path = line.split(" on ")[1].split()[0]

    def kill(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=5)

    def stop(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.kill()
        self.proc.stdout.close()


@pytest.fixture()
def emulator(tmp_path):
    made = []

    def start(*extra):
        em = Emulator(tmp_path / "tendon_board", *extra)
        made.append(em)
        return em
    yield start, tmp_path / "tendon_board"
    for em in made:
        em.stop()


def pump(link, seconds, until=lambda: False, command=None, period=0.1, events=None):
    """Poll the link every 2 ms (bounded by ``seconds``); optionally command every ``period``."""
    end = time.monotonic() + seconds
    next_cmd = time.monotonic()
    while time.monotonic() < end and not until():
        now = time.monotonic()
        ev = link.poll(now)
        if command is not None and now >= next_cmd:
            ev += link.command(command(now), now)
            next_cmd += period
        if events is not None:
            events.extend(ev)
        time.sleep(0.002)


def test_commands_reach_the_emulator_and_telemetry_comes_back(emulator):
    start, path = emulator
    em = start()
    link = TendonLink(LinkConfig(port=str(path)), ChannelMap().for_channels(4))
    try:
        pump(link, 10.0, lambda: link.connected)
        assert link.connected and link.info.n_channels == 4
        assert os.path.realpath(path) == em.path
        pump(link, 1.0, command=lambda t: [4.0, -1.0, 2.0, 0.0])
        v = link.velocities_mm_s
        assert v[0] == pytest.approx(4.0, abs=0.05) and v[2] == pytest.approx(2.0, abs=0.05)   # held exactly (spec §5)
        assert v[1] == 0.0 and link.refused[1]            # at 80 mm: shortening is refused
        assert link.lengths_mm[0] > 82.0
        rate = link.telemetry_rate_hz(time.monotonic())
        # Command-to-telemetry round trip, commands at random phases of the telemetry period.
        rng = np.random.default_rng(1)
        link.rtt_s.clear()
        for _ in range(120):
            pump(link, rng.uniform(0.02, 0.06), command=lambda t: [1.0, 1.0, 1.0, 1.0], period=10.0)
        pump(link, 0.1)
        rtt = 1000 * np.asarray(link.rtt_s)
        assert len(rtt) >= 100 and np.median(rtt) < 50.0   # reported, not a contract: loose under load
        per_cycle = link.counters["bytes_sent"], link.counters["bytes_received"]
        print(f"\ntelemetry {rate:.1f} Hz; command→telemetry RTT median {np.median(rtt):.2f} ms, "
              f"p99 {np.percentile(rtt, 99):.2f} ms (n={len(rtt)}, 20 ms telemetry); bytes sent/received {per_cycle}")
        assert 40.0 < rate < 60.0
        assert link.crc_errors == 0
    finally:
        link.close()


@pytest.mark.parametrize("channels", [6, 10])
def test_three_and_five_module_boards_talk_over_the_same_protocol(emulator, channels):
    """2 channels per module: a board of 6 or 10 channels (10 is the most a frame holds, spec §1)
    connects, every channel moves as commanded and its telemetry comes back."""
    start, path = emulator
    start("--channels", str(channels), "--initial-mm", *["40"] * channels)   # motor mm: tendons at 80 + 40 mm
    link = TendonLink(LinkConfig(port=str(path)), ChannelMap().for_channels(channels))
    try:
        pump(link, 10.0, lambda: link.connected)
        assert link.connected and link.info.n_channels == channels
        command = [2.0 if k % 2 else -2.0 for k in range(channels)]
        pump(link, 1.0, command=lambda t: command)
        assert link.velocities_mm_s.shape == (channels,)
        assert np.allclose(link.velocities_mm_s, command, atol=0.05), link.velocities_mm_s
        assert np.all(np.sign(link.lengths_mm - 120.0) == np.sign(command)), link.lengths_mm
        assert link.crc_errors == 0 and not link.refused.any()
    finally:
        link.close()


def test_a_driver_for_more_channels_than_the_board_has_says_so(emulator):
    start, path = emulator
    start("--channels", "4")
    link = TendonLink(LinkConfig(port=str(path)), ChannelMap().for_channels(6))
    events = []
    try:
        pump(link, 3.0, events=events)
        assert not link.connected
        assert any("6" in text and "4" in text for _, text in events), events
    finally:
        link.close()


def test_noisy_line_costs_frames_not_the_link(emulator):
    start, path = emulator
    start("--corrupt-every", "4")
    link = TendonLink(LinkConfig(port=str(path)), ChannelMap().for_channels(4))
    try:
        pump(link, 10.0, lambda: link.connected)
        n0, e0, t0 = link.telemetry_count, link.crc_errors, time.monotonic()
        pump(link, 2.0, command=lambda t: [1.0, 1.0, 1.0, 1.0])
        got, errors = link.telemetry_count - n0, link.crc_errors - e0
        dt = time.monotonic() - t0
        print(f"\nnoisy line (1 bit flipped in every 4th chunk): {got} telemetry frames in {dt:.2f} s, "
              f"{errors} rejected ({link.decoder.errors})")
        assert link.connected and errors >= 15 and got >= 0.6 * 50 * dt
        assert link.diagnostics(time.monotonic())[2]["crc_errors"] == str(link.crc_errors)
    finally:
        link.close()


def test_emulator_killed_is_detected_and_a_restart_on_the_same_path_reconnects(emulator):
    start, path = emulator
    em = start()
    link = TendonLink(LinkConfig(port=str(path)), ChannelMap().for_channels(4))
    try:
        pump(link, 10.0, lambda: link.connected)
        assert link.connected
        pump(link, 0.3, command=lambda t: [2.0, 2.0, 2.0, 2.0])
        n_before = link.telemetry_count
        t_kill = time.monotonic()
        em.kill()
        ev = []
        pump(link, 1.0, lambda: not link.connected, events=ev)
        t_lost = time.monotonic() - t_kill
        assert not link.connected and t_lost < 1.0
        assert ev and ev[0][0] == ERROR and "link lost" in ev[0][1]
        assert link.diagnostics(time.monotonic())[0] == ERROR
        pump(link, 1.0)
        assert link.telemetry_count <= n_before + 1        # nothing fresh while it is gone
        t_start = time.monotonic()
        em2 = start()
        pump(link, 10.0, lambda: link.connected and link.telemetry is not None)
        t_back = time.monotonic() - t_start
        assert link.connected and link.counters["reconnects"] == 1
        assert os.path.realpath(path) == em2.path
        print(f"\nkill → link lost after {1000 * t_lost:.1f} ms; restart → reconnected after "
              f"{1000 * t_back:.0f} ms (incl. emulator start-up, back-off ≤ 2 s)")
        pump(link, 0.5, command=lambda t: [2.0, 0.0, 0.0, 0.0])
        assert link.velocities_mm_s[0] == pytest.approx(2.0, abs=0.05)   # targets held exactly (spec §5)
    finally:
        link.close()


def test_with_a_state_file_a_restarted_emulator_finds_the_tendons_where_they_were(emulator, tmp_path):
    """A board power cycle with absolute encoders (--state-file): after a SIGKILL the next emulator
    reports the lengths the last one reached, not its initial ones (the simulated arm of the hil
    profile follows those lengths and must not jump)."""
    start, path = emulator
    state = tmp_path / "board_state.json"
    em = start("--state-file", str(state))
    link = TendonLink(LinkConfig(port=str(path)), ChannelMap().for_channels(4))
    try:
        pump(link, 10.0, lambda: link.connected and link.lengths_mm is not None)
        start_mm = np.array(link.lengths_mm)
        pump(link, 1.5, command=lambda t: [6.0, 0.0, 3.0, 0.0])
        pump(link, 0.6, command=lambda t: [0.0, 0.0, 0.0, 0.0])      # at rest before the kill
        before = np.array(link.lengths_mm)
        assert before[0] - start_mm[0] > 5.0 and before[2] - start_mm[2] > 2.5, (start_mm, before)
        em.kill()
        pump(link, 1.0, lambda: not link.connected)
        n = link.telemetry_count
        start("--state-file", str(state))
        pump(link, 10.0, lambda: link.connected and link.telemetry_count > n + 2)
        after = np.array(link.lengths_mm)
        print(f"\nbefore the kill {np.round(before, 3)} mm, after the restart {np.round(after, 3)} mm")
        assert np.max(np.abs(after - before)) < 0.05, (before, after)
    finally:
        link.close()


def test_a_state_file_of_another_board_is_refused_with_a_reason(tmp_path):
    from origami_arm_vs.driver.emulator import DeviceConfig, load_state, save_state
    from origami_arm_vs.errors import ConfigurationError

    f = tmp_path / "state.json"
    assert load_state(str(f), DeviceConfig()) == DeviceConfig()           # none yet: the initial positions
    save_state(str(f), [100.0, 2000.4, 3000.6, 12000.0])
    assert load_state(str(f), DeviceConfig()).initial_counts == (100, 2000, 3001, 12000)
    save_state(str(f), [100.0, 200.0])
    with pytest.raises(ConfigurationError, match="another board"):
        load_state(str(f), DeviceConfig())
    save_state(str(f), [100.0, 200.0, 300.0, 99999.0])                  # beyond the travel
    with pytest.raises(ConfigurationError, match="another board"):
        load_state(str(f), DeviceConfig())
    f.write_text("{not json")
    with pytest.raises(ConfigurationError, match="not an emulator state"):
        load_state(str(f), DeviceConfig())
    # From the command line: a clear error and exit 2, no traceback.
    run = subprocess.run([sys.executable, "-m", "origami_arm_vs.driver.emulator", "--state-file", str(f),
                          "--duration-s", "0.1"], cwd=REPO, capture_output=True, text=True, timeout=30,
                         env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert run.returncode == 2 and "not an emulator state" in run.stderr and "Traceback" not in run.stderr, run


def test_busy_port_is_a_clear_error_and_retried(emulator):
    start, path = emulator
    start()
    first = TendonLink(LinkConfig(port=str(path)), ChannelMap().for_channels(4))
    second = TendonLink(LinkConfig(port=str(path)), ChannelMap().for_channels(4))
    try:
        pump(first, 10.0, lambda: first.connected)
        ev = []
        pump(second, 1.5, events=ev)
        assert not second.connected
        errors = [t for lvl, t in ev if lvl == ERROR]
        assert len(errors) == 1 and "another program holds the port" in errors[0], ev
        first.close()
        pump(second, 5.0, lambda: second.connected)
        assert second.connected
    finally:
        first.close()
        second.close()


def test_board_watchdog_stops_the_motors_within_T_when_the_host_goes_silent(emulator):
    """Judged on the board's own clock (TELEMETRY time_ms, every 5 ms), so host scheduling cannot
    blur it: the first frame echoing the last command's seq bounds its arrival (within one period),
    the first frame with the motors at 0 and the watchdog fault bounds the stop."""
    start, path = emulator
    start("--watchdog-ms", "200")
    port = serial.Serial(str(path), 115200, timeout=0.02)
    dec = wire.FrameDecoder()
    last_seq = 4
    try:
        for seq, msg in enumerate((wire.Hello(), wire.ClearFaults(), wire.SetTelemetry(5),
                                   wire.SetVelocity((500, 500, 500, 500))), start=1):
            port.write(wire.encode_frame(msg, seq))
        t_last = time.monotonic()
        tels = []
        for _ in range(400):                    # ≤ 400 reads of ≤ 20 ms
            tels += [m for m, _s in dec.feed(port.read(4096)) if isinstance(m, wire.Telemetry)]
            if any(m.faults & wire.FAULT_WATCHDOG for m in tels) or time.monotonic() - t_last > 3.0:
                break
        wall = time.monotonic() - t_last
        echoed = [m for m in tels if m.last_cmd_seq == last_seq]
        stopped = [m for m in echoed if m.faults & wire.FAULT_WATCHDOG and all(v == 0 for v in m.velocities)]
        assert echoed and stopped, tels[-1:]
        arrived_by = echoed[0].time_ms / 1000.0          # the command arrived in (this − 5 ms, this]
        stopped_by = stopped[0].time_ms / 1000.0
        moving = [m for m in echoed if m.time_ms / 1000.0 <= arrived_by + 0.2 - 0.01]
        assert moving and all(v > 0 for v in moving[-1].velocities) and not moving[-1].faults  # not early
        upper = stopped_by - (arrived_by - 0.005)
        print(f"\nboard watchdog: motors stopped and fault latched at most {1000 * upper:.0f} ms after the last host "
              f"frame on the board's clock (T = 200 ms); seen by the host {1000 * wall:.0f} ms after sending it")
        assert upper <= 0.2 + 0.015                   # T + one 5 ms control tick + one telemetry period
        assert wall < 0.2 + 1.0                        # and the host saw it promptly (loose: wall clock)
        port.write(wire.encode_frame(wire.SetVelocity((500, 0, 0, 0)), 5))
        errs = []
        for _ in range(50):
            errs += [m for m, _s in dec.feed(port.read(4096)) if isinstance(m, wire.Error)]
            if errs:
                break
        assert errs and errs[0].code == wire.ERR_FAULT_LATCHED
    finally:
        port.close()


def test_a_latched_board_watchdog_is_cleared_by_the_next_motion_command(emulator):
    """The host stalls longer than the board's watchdog (as a loaded machine can at start-up): the
    link says so and holds the motors; the next non-zero command clears the fault and moves."""
    from origami_arm_vs.driver.serial_link import OK, WARN

    start, path = emulator
    start("--watchdog-ms", "200")
    link = TendonLink(LinkConfig(port=str(path)), ChannelMap().for_channels(4))
    try:
        pump(link, 10.0, lambda: link.connected)
        assert link.connected
        time.sleep(0.5)                               # host silent: no heartbeat, no command
        pump(link, 2.0, lambda: link.diagnostics(time.monotonic())[0] == WARN)
        level, message, _ = link.diagnostics(time.monotonic())
        assert level == WARN and message.startswith("board watchdog tripped"), message
        pump(link, 1.0, command=lambda t: [2.0, 2.0, 2.0, 2.0])
        assert link.counters["watchdog_clears"] == 1
        assert link.velocities_mm_s[0] > 1.0, link.velocities_mm_s
        assert link.diagnostics(time.monotonic())[0] == OK, link.diagnostics(time.monotonic())[1]
    finally:
        link.close()
