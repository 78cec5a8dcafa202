"""The tool's web server core without ROS: request checks (Host, Origin, content type), routing,
error answers, the newest-frame slot, and the real ThreadingHTTPServer on a free port."""
import http.client
import json
import threading
import time

import numpy as np
import pytest

from origami_arm_vs.errors import InvalidInputError, UnreachableGoalError
from origami_arm_vs.tool.server import (App, FrameSlot, ToolServer, allowed_host_set, load_assets, parse_body,
                                    request_problem)

PORT = 8080
HOSTS = allowed_host_set(PORT, "127.0.0.1")
SAME = {"Host": "127.0.0.1:8080", "Origin": "http://127.0.0.1:8080", "Content-Type": "application/json"}


def make_app(calls=None):
    calls = [] if calls is None else calls

    def goal(body):
        calls.append(body)
        if body.get("u") == 0:
            raise UnreachableGoalError("too_far", "the goal is beyond reach")
        if body.get("u") == 1:
            raise RuntimeError("boom")
        return {"ok": True}

    frames = FrameSlot()
    return App(frames, lambda since: {"since": since}, {"goal": goal}, HOSTS), calls


def test_host_and_origin_checks():
    lower = {k.lower(): v for k, v in SAME.items()}
    assert request_problem("POST", lower, HOSTS) is None
    assert request_problem("GET", {"host": "localhost:8080"}, HOSTS) is None
    assert "Host" in request_problem("GET", {"host": "evil.example:8080"}, HOSTS)       # DNS rebinding
    assert "Host" in request_problem("GET", {"host": "127.0.0.1:9999"}, HOSTS)
    assert "cross-origin" in request_problem("POST", {**lower, "origin": "http://evil.example"}, HOSTS)
    assert "cross-origin" in request_problem("POST", {**lower, "origin": "null"}, HOSTS)
    no_origin = {k: v for k, v in lower.items() if k != "origin"}
    assert "cross-origin" in request_problem("POST", no_origin, HOSTS)
    assert "cross-site" in request_problem("POST", {**lower, "sec-fetch-site": "cross-site"}, HOSTS)
    assert "Content-Type" in request_problem("POST", {**lower, "content-type": "text/plain"}, HOSTS)
    # Bound to all interfaces: only the names listed are accepted besides loopback.
    hosts = allowed_host_set(8080, "0.0.0.0", ["rig-pc"])
    assert "rig-pc:8080" in hosts and "0.0.0.0:8080" not in hosts


def test_routing_and_error_answers():
    app, calls = make_app()
    page = app.handle("GET", "/", {"Host": "127.0.0.1:8080"})
    assert page.status == 200 and b"<canvas id=\"draw\">" in page.body and page.content_type.startswith("text/html")
    for path in ("/app.js", "/style.css"):
        assert app.handle("GET", path, {"Host": "127.0.0.1:8080"}).status == 200
    assert json.loads(app.handle("GET", "/api/state?since=2.5", SAME).body) == {"since": 2.5}
    assert app.handle("GET", "/api/state?since=nan", SAME).status == 400
    assert app.handle("GET", "/nope", SAME).status == 404
    assert app.handle("POST", "/api/nope", SAME, b"{}").status == 404
    ok = app.handle("POST", "/api/goal", SAME, b'{"u": 5}')
    assert ok.status == 200 and json.loads(ok.body) == {"ok": True}
    far = app.handle("POST", "/api/goal", SAME, b'{"u": 0}')
    assert far.status == 409 and json.loads(far.body)["reason"] == "too_far"
    boom = app.handle("POST", "/api/goal", SAME, b'{"u": 1}')
    assert boom.status == 500 and "Traceback" not in boom.body.decode()
    for body in (b"[1]", b"not json", b'{"u": NaN}', b'{"u": Infinity}'):
        assert app.handle("POST", "/api/goal", SAME, body).status == 400, body
    refused = app.handle("POST", "/api/goal", {**SAME, "Origin": "http://evil.example"}, b'{"u": 5}')
    assert refused.status == 403 and app.refused == 1
    assert len(calls) == 3, "a refused or malformed request never reaches the action"
    assert app.handle("PUT", "/api/goal", SAME).status == 405


def test_parse_body_limits():
    assert parse_body(b"") == {}
    with pytest.raises(InvalidInputError, match="larger"):
        parse_body(b"{" + b" " * 70000 + b"}")


def test_frame_slot_newest_wins_and_long_poll():
    slot = FrameSlot()
    assert slot.wait(0, 0.05) is None                     # nothing yet: times out
    a = np.zeros((8, 8, 3), np.uint8)
    b = np.full((8, 8, 3), 200, np.uint8)
    slot.put(a, 1.0)
    slot.put(b, 2.0)                                      # a is dropped, never queued
    seq, stamp, jpeg = slot.wait(0, 1.0)
    assert (seq, stamp) == (2, 2.0) and jpeg[:2] == b"\xff\xd8"
    assert slot.wait(seq, 0.05) is None                   # nothing newer
    got = []
    t = threading.Thread(target=lambda: got.append(slot.wait(seq, 2.0)))
    t.start()
    time.sleep(0.1)
    slot.put(a, 3.0)
    t.join(3)
    assert got and got[0][0] == 3
    assert slot.idle_s() < 1.0
    waiter = threading.Thread(target=lambda: got.append(slot.wait(99, 5.0)))
    waiter.start()
    slot.close()                                          # a shutdown ends the long polls at once
    waiter.join(1.0)
    assert not waiter.is_alive() and got[-1] is None


def test_assets_are_complete_and_offline():
    assets = load_assets()
    assert set(assets) == {"/", "/app.js", "/style.css"}
    for body, _ in assets.values():
        text = body.decode()
        assert "http://" not in text and "https://" not in text, "the page must not load anything from elsewhere"


def test_real_server_on_a_free_port():
    app, calls = make_app()
    server = ToolServer(app, "127.0.0.1", 0)
    app.allowed_hosts = allowed_host_set(server.port, "127.0.0.1")
    server.start()
    try:
        host = f"127.0.0.1:{server.port}"

        def req(method, path, body=None, headers=None):
            c = http.client.HTTPConnection("127.0.0.1", server.port, timeout=5)
            c.request(method, path, body=body, headers=headers or {})
            r = c.getresponse()
            return r.status, r.getheader("Content-Type"), r.read()

        status, ctype, body = req("GET", "/")
        assert status == 200 and ctype.startswith("text/html")
        headers = {"Origin": f"http://{host}", "Content-Type": "application/json"}
        assert req("POST", "/api/goal", b'{"u": 3}', headers)[0] == 200
        assert req("POST", "/api/goal", b'{"u": 3}', {**headers, "Origin": "http://evil.example"})[0] == 403
        assert req("OPTIONS", "/api/goal", None, headers)[0] == 405  # no CORS preflight grant
        app.frames.put(np.zeros((4, 4, 3), np.uint8), 5.0)
        status, ctype, body = req("GET", "/frame.jpg?after=0")
        assert status == 200 and ctype == "image/jpeg" and body[:2] == b"\xff\xd8"
        assert calls == [{"u": 3}]
    finally:
        server.stop()
