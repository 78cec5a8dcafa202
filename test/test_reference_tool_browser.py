"""The reference tool in a real headless Chromium (Debian chromium + PyPI playwright, doc/design.md §6)
while the launcher's ``sim`` profile runs (arm_simulator rendering images → marker_tracker →
arc_fitter → reference_generator → servo_controller, and reference_tool), separate processes,
private domain, LOCALHOST. A separate rclpy observer checks what the page makes the tool publish.

The tests share one launch and one browser and run in file order: tip-offset click (the arm is
still shrunk; the simulator's automatic click is off), then goals by click-and-drag at two window
sizes (the arm grows), an infeasible goal, obstacles, rqt-style Point clicks, cross-origin
requests, STOP.
Set REFERENCE_TOOL_SCREENSHOT=<path> to keep a screenshot of the page during the run (doc/)."""
import http.client
import json
import math
import os
import pathlib
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import pytest
import yaml

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--disable-quic"]
import cv2
import rclpy  # noqa: F401  (CI must never skip the ROS or the browser tests silently)
from playwright.sync_api import sync_playwright
if not os.access(CHROMIUM, os.X_OK):
    raise RuntimeError(f"{CHROMIUM} is missing: `make venv` installs it (apt-get install chromium)")

from rosgraph import Observer, claim_domain, goal_pose, ros_env, stop_group  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.browser]

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOMAIN = claim_domain()
W, H = 1280, 720
GOAL_1 = (726.0, 450.0, math.radians(112.0))   # the S-shape of make demo
GOAL_2 = (600.0, 430.0, math.radians(70.0))
FAR = (100.0, 650.0, math.radians(180.0))      # beyond the arm's reach
DRAG_CSS = 120.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Graph:
    """The launch, the observer (spun in a thread) and what it saw, with receive times."""

    def __init__(self, tmp: pathlib.Path):
        from geometry_msgs.msg import Point, PointStamped, PoseStamped
        from origami_arm_vs_msgs.msg import (ControllerState, GoalStatus, MarkerPoses, ModuleArcs, Obstacles,
                                             TipOffsetStatus)
        from std_msgs.msg import Float64MultiArray

        from origami_arm_vs.nodes.common import LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS, decode

        self.tmp = tmp
        self.port = _free_port()
        self.calib = tmp / "tip_offset.yaml"
        params = yaml.safe_load((ROOT / "config" / "params.yaml").read_text())
        section = {node: params.setdefault(node, {}).setdefault("ros__parameters", {})
                   for node in ("arm_simulator", "arc_fitter", "reference_tool")}
        section["arm_simulator"].update(render_images=True, auto_tip_click=False)
        section["arc_fitter"]["tip_offset_file"] = str(self.calib)
        section["reference_tool"]["http_port"] = self.port
        pfile = tmp / "params_reference_tool.yaml"
        pfile.write_text(yaml.safe_dump(params))
        env = ros_env(DOMAIN)
        self.logpath = tmp / "launch.log"
        self.log = open(self.logpath, "w")
        self.proc = subprocess.Popen([sys.executable, "-m", "origami_arm_vs.runtime.launch", "--params", str(pfile),
                                      "--domain-id", str(DOMAIN), "--profile", "sim"],
                                     cwd=ROOT, env=env, stdout=self.log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        self.obs = Observer(DOMAIN, "reference_tool_probe")
        node = self.obs.node
        self.seen = {k: [] for k in ("goal", "tip", "tip_status", "command", "status", "truth", "state",
                                             "obstacles", "ee_seen")}
        lock = self.lock = threading.Lock()

        def keep(key, fn):
            def cb(m):
                with lock:
                    self.seen[key].append((time.monotonic(), fn(m)))
            return cb

        node.create_subscription(PoseStamped, "goal_pose", keep("goal", lambda m: (
            m.pose.position.x, m.pose.position.y, 2 * math.atan2(m.pose.orientation.z, m.pose.orientation.w))),
                                 RELIABLE_QOS)
        node.create_subscription(PointStamped, "tip_click", keep("tip", lambda m: (m.point.x, m.point.y)), RELIABLE_QOS)
        node.create_subscription(TipOffsetStatus, "tip_offset_status",
                                 keep("tip_status", lambda m: decode("TipOffsetStatus", m)), LATCHED_QOS)
        node.create_subscription(Float64MultiArray, "tendons/command", keep("command", lambda m: list(m.data)),
                                 RELIABLE_QOS)
        node.create_subscription(GoalStatus, "goal_status", keep("status", lambda m: decode("GoalStatus", m)),
                                 RELIABLE_QOS)
        node.create_subscription(ModuleArcs, "sim/ground_truth", keep("truth", lambda m: decode("ModuleArcs", m)),
                                 RELIABLE_QOS)
        node.create_subscription(ControllerState, "controller_state",
                                 keep("state", lambda m: decode("ControllerState", m)), RELIABLE_QOS)
        node.create_subscription(Obstacles, "obstacles", keep("obstacles", lambda m: decode("Obstacles", m)),
                                 LATCHED_QOS)
        # marker_tracker's frames in which it found the end-effector marker (what arc_fitter needs
        # before it can take a tip click).
        ee_seen = keep("ee_seen", bool)
        node.create_subscription(MarkerPoses, "markers", lambda m: m.ee_detected and ee_seen(m), SENSOR_QOS)
        self.subs = list(node.subscriptions)
        self.goal_pub = node.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS)
        self.rqt_pub = node.create_publisher(Point, "camera/image_annotated_mouse_left", RELIABLE_QOS)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.obs.executor.spin_once(timeout_sec=0.05)

    def items(self, key, after=-math.inf):
        with self.lock:
            return [(t, x) for t, x in self.seen[key] if t > after]

    def wait(self, what: str, cond, timeout_s: float):
        """Poll ``cond()`` (bounded in time); fail with the log tail if the launch died or it timed out."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            value = cond()
            if value:
                return value
            assert self.proc.poll() is None, "the launcher exited:\n" + self.tail()
            time.sleep(0.05)
        pytest.fail(f"timed out after {timeout_s:g} s waiting for {what}\n" + self.tail())

    def tail(self) -> str:
        self.log.flush()
        return self.logpath.read_text(errors="replace")[-4000:]

    def close(self):
        self._stop.set()
        self.thread.join(timeout=5)
        self.obs.close()
        stop_group(self.proc)
        self.log.close()


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    g = Graph(tmp_path_factory.mktemp("reference_tool"))
    try:
        yield g
    finally:
        g.close()


@pytest.fixture(scope="module")
def browser(graph):
    profile = tempfile.mkdtemp(prefix="chromium_profile_")
    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, headless=True,
                                                    args=CHROMIUM_ARGS, viewport={"width": 1400, "height": 1000})
        try:
            page = ctx.pages[0] if ctx.pages else ctx.new_page()
            url = f"http://127.0.0.1:{graph.port}/"
            graph.wait("the tool's web server", lambda: _get(graph.port, "/")[0] == 200, 60)
            # Every topic the tests watch is matched (a volatile message sent before would be lost).
            graph.wait("the observer matched to every publisher",
                       lambda: all(sub.get_publisher_count() > 0 for sub in graph.subs), 60)
            page.goto(url)
            yield ctx, page
        finally:
            ctx.close()
            shutil.rmtree(profile, ignore_errors=True)


def _get(port, path, headers=None):
    try:
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        c.request("GET", path, headers=headers or {})
        r = c.getresponse()
        return r.status, r.read()
    except OSError:
        return None, b""


def _post(port, path, body, headers):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    c.request("POST", path, body=json.dumps(body), headers=headers)
    r = c.getresponse()
    return r.status, json.loads(r.read() or b"{}")


def _box(page):
    """The image element's box (CSS px) and its scale, measured independently of the tool's code."""
    b = page.locator("#draw").bounding_box()
    k = b["width"] / W
    assert abs(b["height"] - H * k) < 1.0, (b, "the image is shown with its aspect ratio")
    return b, k


def _display(page, u, v):
    b, k = _box(page)
    return b["x"] + u * k, b["y"] + v * k


def _drag(page, goal, check_arrow=False):
    u, v, psi = goal
    x0, y0 = _display(page, u, v)
    x1, y1 = x0 + DRAG_CSS * math.cos(psi), y0 + DRAG_CSS * math.sin(psi)
    page.mouse.move(x0, y0)
    page.mouse.down()
    page.mouse.move(x1, y1, steps=6)
    if check_arrow:  # the arrow is drawn while the button is still down
        drawn = page.evaluate("""() => { const c = document.getElementById('draw');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
            let n = 0; for (let i = 3; i < d.length; i += 4) n += d[i] > 0; return n; }""")
        assert drawn > 100, f"no arrow on the canvas while dragging ({drawn} pixels)"
    page.mouse.up()


def _frame_png(page):
    return cv2.imdecode(np.frombuffer(page.locator("#frame").screenshot(), np.uint8), cv2.IMREAD_GRAYSCALE)


def _heading_err_deg(a, b):
    return abs(math.degrees(math.atan2(math.sin(a - b), math.cos(a - b))))


def test_tip_offset_mode_writes_the_calibration_file(graph, browser):
    _, page = browser
    graph.wait("a first frame on the page", lambda: page.evaluate("window.toolStats.frames") > 3, 60)
    t_truth = graph.wait("the simulator's ground truth", lambda: graph.items("truth"), 30)
    truth = t_truth[-1][1]
    tip = (truth["base_u"][1], truth["base_v"][1])  # module 2's base = module 1's tip, shrunk
    # As a user does: click once the tracker shows the end-effector marker (a click before it is
    # refused, "no end-effector marker seen yet"; seen so on a cold clean-clone start).
    graph.wait("the end-effector marker tracked", lambda: len(graph.items("ee_seen")) >= 10 or None, 60)
    assert not graph.calib.exists()
    page.check("input[value=tip]")
    t0 = time.monotonic()
    page.mouse.click(*_display(page, *tip))  # once: the tool re-sends it until arc_fitter answers
    text = graph.wait("the page to show arc_fitter's answer", lambda: (lambda t: t if t.startswith((
        "tip offset set", "tip click refused", "no answer")) else None)(page.inner_text("#message")), 15)
    assert text.startswith("tip offset set: "), text
    got = graph.items("tip", t0)
    assert got, "no tip_click seen by the observer"
    u, v = got[0][1]
    assert math.hypot(u - tip[0], v - tip[1]) < 1.0, (got, tip)
    answers = [a for _, a in graph.items("tip_status", t0)]
    assert answers and all(a["accepted"] and a["saved"] for a in answers), answers
    assert len(got) <= 7, f"{len(got)} sends of one click (at most 1 + tip_click_resends)"
    print(f"\ntip click: {len(got)} send(s) seen by the observer, {len(answers)} answer(s); page: {text}")
    assert graph.calib.exists(), "the page said accepted before arc_fitter saved the calibration"
    saved = yaml.safe_load(graph.calib.read_text())
    assert saved["tip_offsets"] == [{"module": 1, "x_mm": answers[-1]["offset_x_mm"],
                                     "y_mm": answers[-1]["offset_y_mm"]}], (saved, answers)
    x, y = saved["tip_offsets"][0]["x_mm"], saved["tip_offsets"][0]["y_mm"]
    assert f"{x:.1f}, {y:.1f} mm" in text, (text, saved)
    assert page.is_checked("input[value=goal]"), "back in goal mode after the tip click"


@pytest.mark.parametrize("viewport, goal", [((1400, 1000), GOAL_1), ((760, 900), GOAL_2)], ids=["wide", "narrow"])
def test_click_and_drag_publishes_the_gesture_and_the_image_is_live(graph, browser, viewport, goal):
    _, page = browser
    page.set_viewport_size({"width": viewport[0], "height": viewport[1]})
    graph.wait("the page to lay out", lambda: page.evaluate("window.toolStats.frames") > 0, 10)
    time.sleep(0.3)
    t0 = time.monotonic()
    _drag(page, goal, check_arrow=True)
    page.wait_for_selector("#commit:enabled", timeout=10000)
    assert page.is_hidden("#reason")
    assert graph.items("goal", t0) == [], "a preview must not publish"
    page.click("#commit")
    got = graph.wait("goal_pose", lambda: graph.items("goal", t0), 10)
    assert len(got) == 1, got
    u, v, psi = got[0][1]
    assert math.hypot(u - goal[0], v - goal[1]) <= 1.0, (got, goal)
    assert _heading_err_deg(psi, goal[2]) <= 2.0, (math.degrees(psi), math.degrees(goal[2]))
    graph.wait("the goal accepted", lambda: any(s["accepted"] for _, s in graph.items("status", t0)), 15)
    # Live while the arm moves: two screenshots a moment apart differ below the status bar, neither blank.
    graph.wait("the arm moving", lambda: any(max(map(abs, c)) > 0.3 for _, c in graph.items("command", t0)), 15)
    a = _frame_png(page)
    time.sleep(1.5)
    b = _frame_png(page)
    for img in (a, b):
        assert img.std() > 10 and img.max() - img.min() > 100, "blank frame"
    bar = int(40 * a.shape[0] / H)
    changed = int(np.count_nonzero(cv2.absdiff(a[bar:], b[bar:]) > 60))
    assert changed > 30, f"only {changed} pixels changed in 1.5 s of growing"
    shot = os.environ.get("REFERENCE_TOOL_SCREENSHOT")
    if shot and viewport[0] == 1400:
        page.screenshot(path=shot)


def test_stream_numbers(graph, browser):
    """Frame rate and latency seen by the page (capture stamp → decoded in the browser), page size."""
    _, page = browser
    n0 = page.evaluate("window.toolStats.frames")
    time.sleep(3.0)
    st = page.evaluate("window.toolStats")
    size = sum(len(_get(graph.port, p, {"Host": f"127.0.0.1:{graph.port}"})[1]) for p in ("/", "/app.js", "/style.css"))
    print(f"\nreference tool stream: {st['fps']:.1f} frames/s, latency mean {st['latencyMs']:.0f} ms "
          f"max {st['latencyMsMax']:.0f} ms over the last 60 frames, {(st['frames'] - n0) / 3.0:.1f} frames/s counted; "
          f"mean JPEG {st['bytes'] / max(st['frames'], 1) / 1024:.0f} KiB; page load {size} bytes")
    assert st["frames"] - n0 >= 15, st  # the camera runs at 30 Hz: at least 5 frames/s arrive
    assert 0 < st["latencyMs"] < 1000, st
    # One s and one kappa plot per module of the node's arm, built from /api/state's n_modules.
    status, body = _get(graph.port, "/api/state?since=0", {"Host": f"127.0.0.1:{graph.port}"})
    n = json.loads(body)["n_modules"]
    assert status == 200 and n == 2
    assert page.locator("#plots canvas.plot").count() == 2 * n
    assert page.locator("#plots figcaption").all_inner_texts() == [
        f"module {m}: {f}" for m in range(1, n + 1) for f in ("s (px)", "κ (1/px)")]


def test_annotated_image_topic(graph, browser):
    """camera/image_annotated carries the overlay (status bar, arcs) on the camera frame while subscribed."""
    from sensor_msgs.msg import Image

    from origami_arm_vs.nodes.common import SENSOR_QOS

    got = []
    sub = graph.obs.node.create_subscription(Image, "camera/image_annotated", lambda m: got.append(
        (time.monotonic(), m.width, m.height, m.encoding,
         np.frombuffer(m.data, np.uint8).reshape(m.height, m.width, 3).copy())),
        SENSOR_QOS)
    try:
        graph.wait("annotated images", lambda: len(got) >= 3, 20)
        t0, n0 = time.monotonic(), len(got)
        time.sleep(2.0)
        rate = (len(got) - n0) / (time.monotonic() - t0)
    finally:
        graph.obs.node.destroy_subscription(sub)
    t, w, h, enc, img = got[-1]
    assert (w, h, enc) == (W, H, "bgr8")
    assert img[5:30, 2:6].max() < 10, "the black status bar of the overlay"
    assert img[H - 5, W - 5].min() > 150, "the camera's light background elsewhere"
    print(f"\ncamera/image_annotated: {rate:.1f} images/s received over 2 s")
    assert rate > 2.0


def test_infeasible_goal_shows_its_reason_and_publishes_nothing(graph, browser):
    _, page = browser
    t0 = time.monotonic()
    _drag(page, FAR)
    page.wait_for_selector("#reason:visible", timeout=10000)
    assert "too far" in page.inner_text("#reason")
    assert page.is_disabled("#commit")
    # Sending it anyway (as a script could) is refused with the reason.
    res = page.evaluate("""async (g) => { const r = await fetch('/api/goal', {method: 'POST',
        headers: {'Content-Type': 'application/json'}, body: JSON.stringify(g)});
        return [r.status, await r.json()]; }""", {"u": FAR[0], "v": FAR[1], "psi": FAR[2]})
    assert res[0] == 409 and res[1]["reason"] == "too_far", res
    time.sleep(2.0)
    assert graph.items("goal", t0) == []


def test_obstacles_drawn_on_the_page_reach_the_reference_generators_ik(graph, browser):
    _, page = browser
    u, v, psi = GOAL_1
    t0 = time.monotonic()
    page.check("input[value=obstacle]")
    page.mouse.move(*_display(page, u - 30, v - 30))
    page.mouse.down()
    page.mouse.move(*_display(page, u + 30, v + 30), steps=4)
    page.mouse.up()
    got = graph.wait("the obstacle set", lambda: graph.items("obstacles", t0), 10)[-1][1]
    assert got["n_obstacles"] == 1
    rect = (got["u_min"][0], got["v_min"][0], got["u_max"][0], got["v_max"][0])
    assert np.allclose(rect, (u - 30, v - 30, u + 30, v + 30), atol=1.0), rect
    page.check("input[value=goal]")
    _drag(page, GOAL_1)
    graph.wait("the preview's reason",
               lambda: page.is_visible("#reason") and "blocked by obstacle" in page.inner_text("#reason"), 10)
    # The reference generator plans with the same obstacles: the goal sent straight to it is refused.
    t1 = time.monotonic()
    goal = goal_pose(u, v, math.degrees(psi))
    graph.goal_pub.publish(goal)
    status = graph.wait("the generator's verdict", lambda: graph.items("status", t1), 10)[0][1]
    assert not status["accepted"] and status["reason"] == 4, status  # REASON_BLOCKED_BY_OBSTACLE
    page.click("#clear-obstacles")
    graph.wait("the cleared set", lambda: any(o["n_obstacles"] == 0 for _, o in graph.items("obstacles", t1)), 10)


def test_rqt_point_clicks_set_a_goal(graph, browser):
    from geometry_msgs.msg import Point

    graph.wait("the tool's rqt subscription", lambda: graph.rqt_pub.get_subscription_count() > 0, 10)
    u, v, psi = GOAL_1
    t0 = time.monotonic()
    graph.rqt_pub.publish(Point(x=u, y=v, z=0.0))
    time.sleep(0.5)
    assert graph.items("goal", t0) == [], "one click is only the position"
    graph.rqt_pub.publish(Point(x=u + 50 * math.cos(psi), y=v + 50 * math.sin(psi), z=0.0))
    got = graph.wait("goal_pose from the rqt clicks", lambda: graph.items("goal", t0), 10)
    gu, gv, gpsi = got[0][1]
    assert math.hypot(gu - u, gv - v) < 1e-6 and _heading_err_deg(gpsi, psi) < 0.01, got


def test_cross_origin_posts_are_refused(graph, browser):
    ctx, _ = browser
    stopped = 7  # ControllerState STATUS_STOPPED
    host = f"127.0.0.1:{graph.port}"
    stop = {"name": "stop"}
    json_ct = {"Content-Type": "application/json"}
    assert _post(graph.port, "/api/service", stop, {**json_ct, "Host": host, "Origin": "http://evil.example"})[0] == 403
    assert _post(graph.port, "/api/service", stop, {**json_ct, "Host": host})[0] == 403  # no Origin
    assert _post(graph.port, "/api/service", stop, {**json_ct, "Host": f"evil.example:{graph.port}",
                                                    "Origin": f"http://evil.example:{graph.port}"})[0] == 403
    # A page of another origin, in the same browser: a simple (no-preflight) POST and a JSON one.
    t0 = time.monotonic()
    evil = ctx.new_page()
    try:
        evil.goto("data:text/html,<p>another site</p>")
        out = evil.evaluate("""async (url) => {
            const simple = await fetch(url, {method: 'POST', mode: 'no-cors', body: '{"name": "stop"}',
                                             headers: {'Content-Type': 'text/plain'}}).then(() => 'sent', e => 'error');
            const json = await fetch(url, {method: 'POST', body: '{"name": "stop"}',
                                           headers: {'Content-Type': 'application/json'}})
                .then(r => r.status, e => 'blocked');
            return [simple, json]; }""", f"http://{host}/api/service")
    finally:
        evil.close()
    assert out[1] == "blocked", out
    time.sleep(1.0)
    states = graph.items("state", t0)
    assert states and all(s["status"] != stopped for _, s in states), "a cross-origin request stopped the arm"


def test_stop_button_zeroes_the_command_and_keeps_it_zero(graph, browser):
    """Judged by the servo's own stamp of its STOPPED state (ROS time = this machine's wall clock):
    the observer's receive times also carry this test process's own scheduling delays. The latency
    is printed: its target (one control period, 100 ms) is a speed figure, which a loaded 2-core
    machine misses by up to ~0.5 s through the browser, HTTP and service hops; the test holds the
    safety bound, a stop within 1 s, and that nothing moves after it."""
    _, page = browser
    graph.wait("a moving command",
               lambda: any(max(map(abs, c)) > 0.0 for _, c in graph.items("command", time.monotonic() - 1.0)), 20)
    t_click, wall_click = time.monotonic(), time.time()
    page.click("#stop")
    graph.wait("the stop service's answer on the page", lambda: page.inner_text("#message").startswith("stop:"), 5)
    time.sleep(1.0)
    stopped = [s for _, s in graph.items("state", t_click) if s["status"] == 7]  # STATUS_STOPPED
    assert stopped, "the servo never reported STOPPED"
    zeroed_after = stopped[0]["stamp"] - wall_click
    after = graph.items("command", t_click)
    zeros = [t for t, c in after if max(map(abs, c)) == 0.0]
    assert zeros, "no zero command after STOP"
    print(f"\nSTOP: the servo zeroed the command {1000 * zeroed_after:.0f} ms after the click "
          f"(seen by the observer after {1000 * (zeros[0] - t_click):.0f} ms)")
    assert -0.01 < zeroed_after < 1.0, f"the servo zeroed the command {zeroed_after:.3f} s after the click"
    assert zeros[0] - t_click < 1.0
    assert all(max(map(abs, c)) == 0.0 for t, c in after if t >= zeros[0]), "non-zero command after the stop"
