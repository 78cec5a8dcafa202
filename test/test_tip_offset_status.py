"""arc_fitter answers every tip click on ``tip_offset_status``: refused with the right reason, or
accepted with the offset it saved; a re-sent click (same stamp) gets the same answer and is not
applied twice; a late subscriber still gets the latest answer (transient local).

arc_fitter runs alone as a real process (config/params.yaml plus a tip_offset_file in the test's
temp directory) in a private domain on loopback; the test is a second rclpy participant that sends
it marker frames of the core simulator's shrunk arm, tip clicks and a reference."""
import math
import time

import numpy as np
import pytest
import yaml

from rosgraph import Observer, claim_domain, start_node, stop_group  # noqa: E402

pytestmark = pytest.mark.ros

DOMAIN = claim_domain()


class Probe:
    """The observer with arc_fitter's inputs and its answers, keyed by the clicks' exact stamps."""

    def __init__(self, proc, log_path):
        from geometry_msgs.msg import PointStamped
        from origami_arm_vs_msgs.msg import Features, MarkerPoses, Reference, TipOffsetStatus

        from origami_arm_vs.nodes.common import LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS

        self.proc, self.log_path = proc, log_path
        self.obs = Observer(DOMAIN, "tip_offset_probe")
        node = self.obs.node
        self.answers, self.features = [], []
        self.status_sub = node.create_subscription(TipOffsetStatus, "tip_offset_status", self.answers.append,
                                                   LATCHED_QOS)
        node.create_subscription(Features, "features", self.features.append, SENSOR_QOS)
        self.click_pub = node.create_publisher(PointStamped, "tip_click", RELIABLE_QOS)
        self.markers_pub = node.create_publisher(MarkerPoses, "markers", SENSOR_QOS)
        self.ref_pub = node.create_publisher(Reference, "reference", RELIABLE_QOS)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def until(self, what: str, cond, timeout_s: float = 10.0):
        ok = self.obs.spin_until(lambda: self.proc.poll() is not None or cond(), timeout_s)
        assert self.proc.poll() is None, f"arc_fitter exited:\n{self.log()}"
        assert ok, f"timed out after {timeout_s:g} s waiting for {what}:\n{self.log()}"

    def click(self, u: float, v: float, stamp_ns: int | None = None):
        from geometry_msgs.msg import PointStamped

        msg = PointStamped()
        ns = time.time_ns() if stamp_ns is None else stamp_ns
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        msg.header.frame_id = "camera_optical"
        msg.point.x, msg.point.y = float(u), float(v)
        return msg

    def send_click(self, msg) -> list:
        """Publish ``msg`` once and wait for an answer echoing its stamp; every answer to it."""
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        n0 = len(self.answered(key))
        self.click_pub.publish(msg)
        self.until(f"the answer to the click stamped {key}", lambda: len(self.answered(key)) > n0)
        return self.answered(key)

    def answered(self, key) -> list:
        from origami_arm_vs.nodes.common import decode

        return [decode("TipOffsetStatus", a) for a in self.answers
                if (a.click_stamp.sec, a.click_stamp.nanosec) == key]

    def close(self):
        self.obs.close()


def shrunk_frames(n: int = 2):
    """MarkerPoses values of the core simulator's shrunk, resting ``n``-module arm (with pixel
    noise), and the pixel of module 1's tip (n = 2) or of every boundary's tip (a list, n > 2)."""
    from origami_arm_vs.nodes.arm_simulator import marker_values
    from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig

    sim = ArmSimulator(SimConfig(n_modules=n, offset_error=(0.0,) * n, actuator_gain_error=(0.0,) * n,
                                 pixel_noise_px=0.3, seed=5))
    sim.step(np.zeros(2 * n), 3.0)
    frames = [f for f in sim.poll_frames() if f.base is not None and f.ee is not None]
    assert len(frames) >= 60
    side = sim.config.marker_side_mm
    tips = [tuple(sim.shrunk_tip_click_px(i)) for i in range(n - 1)]
    return (lambda i, stamp: marker_values(frames[i % len(frames)], side, stamp)), (tips[0] if n == 2 else tips)


def test_every_tip_click_is_answered_with_the_right_reason(tmp_path):
    from origami_arm_vs_msgs.msg import TipOffsetStatus as T

    from origami_arm_vs.nodes.common import encode

    calib = tmp_path / "tip_offset.yaml"
    log_path = tmp_path / "arc_fitter.log"
    log = open(log_path, "w")
    proc = start_node("arc_fitter", {"tip_offset_file": str(calib)}, tmp_path, log, DOMAIN)
    probe = None
    try:
        probe = Probe(proc, log_path)
        probe.until("arc_fitter's subscriptions and its status publisher",
                    lambda: all(p.get_subscription_count() > 0 for p in (probe.click_pub, probe.markers_pub,
                                                                          probe.ref_pub))
                    and probe.status_sub.get_publisher_count() > 0, 20.0)
        values, tip = shrunk_frames()
        frame_no = iter(range(10_000))

        def send_frames(k: int):
            for _ in range(k):
                probe.markers_pub.publish(encode("MarkerPoses", values(next(frame_no), probe.obs.now())))
                probe.obs.spin_for(0.02)

        # 1. Before any marker frame: refused, nothing to measure the offset in; the stamp echoed exactly.
        first = probe.click(*tip)
        (a,) = probe.send_click(first)
        assert (a["accepted"], a["reason"], a["saved"]) == (False, T.REASON_NO_EE_MARKER, False), a
        assert (a["click_u"], a["click_v"], a["frame_id"]) == (tip[0], tip[1], "camera_optical"), a
        assert not calib.exists()

        # 2. Markers seen; a click that is no pixel: refused as an invalid click.
        send_frames(30)
        (a,) = probe.send_click(probe.click(math.nan, 100.0))
        assert (a["accepted"], a["reason"], a["click_u"]) == (False, T.REASON_INVALID_CLICK, 0.0), a

        # 3. module 1's tip: accepted, saved, and the file holds the offset the answer names.
        good = probe.click(*tip)
        (a,) = probe.send_click(good)
        assert (a["accepted"], a["reason"], a["module"], a["saved"]) == (True, T.REASON_NONE, 0, True), a
        saved = yaml.safe_load(calib.read_text())["tip_offsets"]
        assert saved == [{"module": 1, "x_mm": a["offset_x_mm"], "y_mm": a["offset_y_mm"]}], (saved, a)
        file_id = (calib.stat().st_ino, calib.stat().st_mtime_ns)

        # 4. The same click again (a re-send that crossed the answer), after newer frames that would
        #    give a slightly other offset: the same answer again, not applied or saved twice.
        send_frames(15)
        again = probe.send_click(good)
        assert len(again) == 2 and again[1]["accepted"], again
        assert {k: again[1][k] for k in ("offset_x_mm", "offset_y_mm", "saved", "reason", "click_stamp")} == \
            {k: a[k] for k in ("offset_x_mm", "offset_y_mm", "saved", "reason", "click_stamp")}
        assert (calib.stat().st_ino, calib.stat().st_mtime_ns) == file_id, "the repeat rewrote the calibration"
        probe.until("the repeat in the log", lambda: "answered again, not applied twice" in probe.log(), 5.0)

        # 5. Module 1 grows and is frozen (features flow; the reference moves to module 2): refused.
        for _ in range(20):
            send_frames(5)
            if probe.features:
                break
        assert probe.features, f"no features after the accepted click:\n{probe.log()}"
        # As the generator does: module 1 active (it publishes from its start), then module 2. A fitter
        # whose first reference already names module 2 joined mid-growth and freezes nothing.
        for active in (0, 1):
            probe.ref_pub.publish(encode("Reference", {"stamp": probe.obs.now(), "active": active, "s_ref": 100.0,
                                                       "kappa_ref": 0.0, "s_dot_ref": 0.0, "kappa_dot_ref": 0.0,
                                                       "phase": 1, "n_modules": 2}))
            send_frames(3)
        probe.until("module 1 frozen", lambda: "module 1 frozen" in probe.log())
        late = probe.click(*tip)
        (a,) = probe.send_click(late)
        assert (a["accepted"], a["reason"], a["saved"]) == (False, T.REASON_ALREADY_GROWN, False), a
        assert (calib.stat().st_ino, calib.stat().st_mtime_ns) == file_id

        # 6. A subscriber that comes late still gets the latest answer (transient local), only that one.
        from origami_arm_vs_msgs.msg import TipOffsetStatus

        from origami_arm_vs.nodes.common import LATCHED_QOS

        late_box = []
        probe.obs.node.create_subscription(TipOffsetStatus, "tip_offset_status", late_box.append, LATCHED_QOS)
        probe.until("the latched answer", lambda: late_box, 10.0)
        probe.obs.spin_for(0.5)
        assert [(m.click_stamp.sec, m.click_stamp.nanosec) for m in late_box] == \
            [(late.header.stamp.sec, late.header.stamp.nanosec)]
    finally:
        if probe is not None:
            probe.close()
        stop_group(proc)
        log.close()
    text = log_path.read_text()
    for words in ("tip click ignored: no end-effector marker seen yet", "tip click rejected",
                  "tip-offset calibration saved to", "tip click ignored: module 1 has already grown"):
        assert words in text, (words, text)
    assert "Traceback" not in text, text


def test_three_modules_clicks_set_module_1_then_2_then_start_over(tmp_path):
    """n_modules 3: the first click sets module 1's tip (index 0), the second module 2's (index 1);
    features only then; a third click starts a new calibration at module 1, dropping module 2's, and
    its repeat (same stamp) does not move on to module 2."""
    from origami_arm_vs_msgs.msg import TipOffsetStatus as T

    from origami_arm_vs.nodes.common import encode

    calib = tmp_path / "tip_offset.yaml"
    log_path = tmp_path / "arc_fitter.log"
    log = open(log_path, "w")
    proc = start_node("arc_fitter", {"tip_offset_file": str(calib), "n_modules": 3}, tmp_path, log, DOMAIN)
    probe = None
    try:
        probe = Probe(proc, log_path)
        probe.until("arc_fitter's subscriptions and its status publisher",
                    lambda: all(p.get_subscription_count() > 0 for p in (probe.click_pub, probe.markers_pub))
                    and probe.status_sub.get_publisher_count() > 0, 20.0)
        values, tips = shrunk_frames(3)
        frame_no = iter(range(10_000))

        def send_frames(k: int):
            for _ in range(k):
                probe.markers_pub.publish(encode("MarkerPoses", values(next(frame_no), probe.obs.now())))
                probe.obs.spin_for(0.02)

        def saved_modules():
            return [e["module"] for e in yaml.safe_load(calib.read_text())["tip_offsets"]]

        send_frames(30)
        probe.until("a first frame judged", lambda: "waiting for the tip-offset click" in probe.log(), 10.0)
        # 1. Module 1's tip: index 0, saved alone; module 2's still missing, so no features yet.
        (a,) = probe.send_click(probe.click(*tips[0]))
        assert (a["accepted"], a["reason"], a["module"], a["saved"]) == (True, T.REASON_NONE, 0, True), a
        assert saved_modules() == [1]
        first = (a["offset_x_mm"], a["offset_y_mm"])
        send_frames(30)
        assert not probe.features, "features with module 2's tip offset missing"
        probe.until("the log asking for module 2's tip", lambda: "now click module 2's tip" in probe.log(), 5.0)

        # 2. Module 2's tip: index 1, both saved, a different offset (the tip 113 px further up
        #    the arm), and now features flow.
        (a,) = probe.send_click(probe.click(*tips[1]))
        assert (a["accepted"], a["reason"], a["module"], a["saved"]) == (True, T.REASON_NONE, 1, True), a
        assert saved_modules() == [1, 2]
        assert abs(a["offset_x_mm"] - first[0]) + abs(a["offset_y_mm"] - first[1]) > 50.0, (a, first)
        for _ in range(20):
            send_frames(5)
            if probe.features:
                break
        assert probe.features, f"no features with both tip offsets set:\n{probe.log()}"

        # 3. All set: the next click starts over at module 1 and drops module 2's offset.
        redo = probe.click(*tips[0])
        (a,) = probe.send_click(redo)
        assert (a["accepted"], a["module"], a["saved"]) == (True, 0, True), a
        assert saved_modules() == [1]
        probe.until("the new calibration in the log", lambda: "starts a new calibration" in probe.log(), 5.0)
        # Its repeat (a re-send that crossed the answer) is not a click for module 2.
        again = probe.send_click(redo)
        assert len(again) == 2 and again[1]["module"] == 0, again
        assert saved_modules() == [1]
    finally:
        if probe is not None:
            probe.close()
        stop_group(proc)
        log.close()
    text = log_path.read_text()
    for words in ("tip offset of module 1 (tip 1 of 2)", "tip offset of module 2 (tip 2 of 2)", "all 2 tip(s) set",
                  "module 2's offset is dropped"):
        assert words in text, (words, text)
    assert "Traceback" not in text, text


def _post_tip(port: int, timeout_s: float) -> tuple[int, dict]:
    import http.client
    import json

    c = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout_s)
    host = f"127.0.0.1:{port}"
    c.request("POST", "/api/tip", body=json.dumps({"x": 640.0, "y": 160.0, "w": 1280.0, "h": 720.0}),
              headers={"Host": host, "Origin": f"http://{host}", "Content-Type": "application/json"})
    r = c.getresponse()
    return r.status, json.loads(r.read() or b"{}")


def test_the_tool_sends_a_click_again_until_arc_fitter_answers(tmp_path):
    """The lost-click case itself: the tool's first tip_click goes out before arc_fitter exists.
    Without an arc_fitter the page hears "no answer" after a bounded number of sends; with one
    started after the click, a re-send reaches it and its answer (here: refused, no marker seen)
    is what the page is told."""
    import socket
    import threading

    from geometry_msgs.msg import PointStamped

    from origami_arm_vs.nodes.common import RELIABLE_QOS
    from origami_arm_vs.tool.tip_ack import NO_ANSWER

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    resend_s, resends = 0.25, 40   # a 10 s window: room for arc_fitter's start-up on a loaded machine
    http_timeout = 1.5 * (resends + 1) * resend_s + 10.0  # beyond the tool's own bound (PendingTipClick.wait_bound_s)
    log_path = tmp_path / "nodes.log"
    log = open(log_path, "w")
    procs = [start_node("reference_tool", {"http_port": port, "tip_click_resend_s": resend_s,
                                           "tip_click_resends": resends}, tmp_path, log, DOMAIN)]
    obs = Observer(DOMAIN, "tip_resend_probe")
    spin, spinner = threading.Event(), None
    try:
        sends = []
        sub = obs.node.create_subscription(PointStamped, "tip_click", sends.append, RELIABLE_QOS)
        obs.spin_until(lambda: sub.get_publisher_count() > 0 or procs[0].poll() is not None, 30.0)
        assert procs[0].poll() is None and sub.get_publisher_count() > 0, log_path.read_text()
        # The probe's reader has matched the tool's writer; the writer matches the reader on its own
        # discovery, a moment later (before that a send to the probe would be lost, the very gap here).
        obs.spin_for(1.0)
        def spin_until_set():
            while not spin.is_set():
                obs.executor.spin_once(timeout_sec=0.05)
        spinner = threading.Thread(target=spin_until_set, daemon=True)
        spinner.start()

        # 1. Nobody answers: the click is sent 1 + resends times, then the page is told so.
        status, got = _post_tip(port, http_timeout)
        assert status == 200, got
        assert (got["answered"], got["accepted"], got["sends"], got["message"]) == (False, False, resends + 1,
                                                                                     NO_ANSWER), got
        end = time.monotonic() + 5.0
        while len(sends) < resends + 1 and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(3 * resend_s)  # and no more after the verdict
        assert len(sends) == resends + 1, f"{len(sends)} tip_click messages for one unanswered click"
        assert len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in sends}) == 1, "one stamp per click"

        # 2. arc_fitter starts after the click went out: a re-send reaches it, and its answer is the page's.
        box = {}
        poster = threading.Thread(target=lambda: box.update(res=_post_tip(port, http_timeout)))
        poster.start()
        procs.append(start_node("arc_fitter", {}, tmp_path, log, DOMAIN))
        poster.join(timeout=http_timeout + 5.0)
        assert not poster.is_alive()
        status, got = box["res"]
        assert status == 200, got
        assert (got["answered"], got["accepted"], got["reason"]) == (True, False, "no_ee_marker"), (got,
                                                                                                 log_path.read_text())
        assert got["message"].startswith("tip click refused: arc_fitter has not seen the end-effector marker"), got
        assert 2 <= got["sends"] <= resends + 1, got
    finally:
        spin.set()
        if spinner is not None:
            spinner.join(timeout=5)
        obs.close()
        for p in procs:
            stop_group(p)
        log.close()
    text = log_path.read_text()
    assert "no answer from arc_fitter to the tip click after 41 send(s)" in text, text
    assert "arc_fitter answered the tip click after" in text and "Traceback" not in text, text
