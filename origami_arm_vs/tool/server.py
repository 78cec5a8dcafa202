"""The click tool's web server core: routing, request checks, page assets, the newest-frame slot.

Standard library only (``http.server.ThreadingHTTPServer``); no ROS. The node
(``nodes/reference_tool.py``) hands frames to a :class:`FrameSlot` and the actions to an
:class:`App` as plain callables; everything here is testable without ROS or a browser.

Routes
  ``GET /``, ``/app.js``, ``/style.css``   the page (package data in ``origami_arm_vs/web/``;
                                            no CDN, works offline)
  ``GET /frame.jpg?after=N``                the newest annotated frame as JPEG once its sequence
                                            number is > N (long poll, at most :data:`FRAME_WAIT_S`;
                                            204 when none came); headers ``X-Frame-Seq``,
                                            ``X-Frame-Stamp`` (capture time, s, ROS/wall clock)
  ``GET /api/state?since=T``                JSON: status, last goal verdict, plot samples after T
  ``POST /api/<action>``                    JSON object in, JSON object out; the node's actions
                                            (``preview``, ``goal``, ``tip``, ``service``, ``obstacles``;
                                            ``tip`` answers once arc_fitter has, within a few s)

Safety: every request must name this server in ``Host`` (loopback names and the bound address,
plus ``allowed_hosts``), which stops DNS rebinding. Every POST must carry ``Origin`` equal to
``http://<Host>`` and ``Content-Type: application/json``: a page of another origin cannot send
that without a CORS preflight, which this server never grants — so no other web page can move the
arm. Refusals are 403 with the reason. Bad input (:class:`~origami_arm_vs.errors.InvalidInputError`)
is 400, an infeasible or not-yet-possible action (other :class:`OrigamiArmError`) 409, both with a
JSON ``{"error": ..., "reason": ...}``; an unexpected exception is 500 with its one-line message,
never a traceback to the client.
"""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Callable, Mapping, Optional
from urllib.parse import parse_qs, urlsplit

from origami_arm_vs.control.sequencer import IK_PARAMETERS
from origami_arm_vs.errors import InvalidInputError, OrigamiArmError
from origami_arm_vs.parameters import DIMENSIONLESS, MOUNTS, N_MODULES, NOT_A_NUMBER, OBSTACLES, Param

ASSET_DIR = Path(__file__).resolve().parent / "web"
#: URL path → (file in ASSET_DIR, content type).
ASSETS = {"/": ("index.html", "text/html; charset=utf-8"),
          "/app.js": ("app.js", "text/javascript; charset=utf-8"),
          "/style.css": ("style.css", "text/css; charset=utf-8")}
MAX_BODY = 64 * 1024
FRAME_WAIT_S = 2.0
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")


def load_assets(directory: Path = ASSET_DIR) -> dict[str, tuple[bytes, str]]:
    """URL path → (bytes, content type) of the page files; a missing file is a ConfigurationError."""
    from origami_arm_vs.errors import ConfigurationError

    out = {}
    for path, (name, ctype) in ASSETS.items():
        f = Path(directory) / name
        try:
            out[path] = (f.read_bytes(), ctype)
        except OSError as exc:
            raise ConfigurationError(f"page asset {f} is missing ({exc}); reinstall the package") from None
    return out


def allowed_host_set(port: int, bind_address: str, extra=()) -> frozenset:
    """``host:port`` strings a request's Host header may name."""
    names = set(LOOPBACK_NAMES) | {h for h in extra if h}
    if bind_address and bind_address not in ("0.0.0.0", "::"):
        names.add(f"[{bind_address}]" if ":" in bind_address else bind_address)
    return frozenset(f"{n.lower()}:{int(port)}" for n in names)


def request_problem(method: str, headers: Mapping[str, str], allowed_hosts: frozenset) -> Optional[str]:
    """Why this request must be refused (403), or None. ``headers`` keys are lower case."""
    host = headers.get("host", "").strip().lower()
    if host not in allowed_hosts:
        return f"Host {host!r} is not this server (allowed: {', '.join(sorted(allowed_hosts))})"
    if method == "POST":
        origin = headers.get("origin", "").strip().lower()
        if origin != f"http://{host}":
            return f"cross-origin request refused: Origin {origin or '(none)'!r} is not http://{host}"
        site = headers.get("sec-fetch-site", "same-origin").strip().lower()
        if site not in ("same-origin", "none"):
            return f"cross-site request refused (Sec-Fetch-Site: {site})"
        ctype = headers.get("content-type", "").split(";")[0].strip().lower()
        if ctype != "application/json":
            return f"POST needs Content-Type: application/json, got {ctype or '(none)'!r}"
    return None


def parse_body(body: bytes) -> dict:
    """A POST body as a JSON object (NaN and Infinity literals refused)."""
    if len(body) > MAX_BODY:
        raise InvalidInputError(f"request body larger than {MAX_BODY} bytes")
    def bad_constant(name):
        raise InvalidInputError(f"{name} is not a valid number here")
    try:
        data = json.loads(body.decode("utf-8") or "{}", parse_constant=bad_constant)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInputError(f"request body is not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise InvalidInputError("request body must be a JSON object")
    return data


def _json_default(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if hasattr(x, "tolist"):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def to_json(data) -> bytes:
    return json.dumps(data, default=_json_default, allow_nan=False, separators=(",", ":")).encode()


@dataclass
class Response:
    status: int
    body: bytes = b""
    content_type: str = "application/json"
    headers: dict = field(default_factory=dict)


def json_response(status: int, data) -> Response:
    return Response(status, to_json(data))


def error_response(exc: Exception) -> Response:
    reason = getattr(exc, "reason", None)
    if isinstance(exc, InvalidInputError):
        status = 400
    elif isinstance(exc, OrigamiArmError):
        status = 409
    else:
        status = 500
    msg = str(exc) if status != 500 else f"internal error: {type(exc).__name__}: {exc}"
    return json_response(status, {"error": msg, "reason": reason})


class FrameSlot:
    """The newest frame, handed from the ROS side to the HTTP threads; newest wins, old ones drop.

    :meth:`put` stores a BGR array (no copy, no encoding: the ROS callback stays short); the first
    HTTP request for a frame encodes it to JPEG once (cached for the other readers).
    """

    def __init__(self, jpeg_quality: int = 80):
        self.quality = int(jpeg_quality)
        self._cond = threading.Condition()
        self._seq = 0
        self._stamp = 0.0
        self._image = None
        self._jpeg: Optional[bytes] = None
        self._closed = False
        self._asked = -math.inf

    def idle_s(self) -> float:
        """Seconds since a reader last asked for a frame (inf if never)."""
        return time.monotonic() - self._asked

    def put(self, image, stamp: float) -> int:
        with self._cond:
            self._seq += 1
            self._image, self._stamp, self._jpeg = image, float(stamp), None
            self._cond.notify_all()
            return self._seq

    @property
    def seq(self) -> int:
        return self._seq

    def latest(self):
        """(seq, stamp, BGR image) of the newest frame, or None."""
        with self._cond:
            return None if self._image is None else (self._seq, self._stamp, self._image)

    def wait(self, after: int, timeout_s: float = FRAME_WAIT_S):
        """(seq, stamp, jpeg bytes) of the first frame newer than ``after``, or None on timeout."""
        import cv2

        deadline = time.monotonic() + max(0.0, float(timeout_s))
        self._asked = time.monotonic()
        with self._cond:
            while not self._closed and (self._image is None or self._seq <= after):
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
            if self._closed:
                return None
            seq, stamp, image, jpeg = self._seq, self._stamp, self._image, self._jpeg
        if jpeg is None:
            ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
            if not ok:
                raise OrigamiArmError("JPEG encoding failed")
            jpeg = buf.tobytes()
            with self._cond:
                if self._seq == seq:
                    self._jpeg = jpeg
        return seq, stamp, jpeg

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()


class App:
    """Routing of one request to the assets, the frame slot and the actions (no sockets)."""

    def __init__(self, frames: FrameSlot, state: Callable[[float], dict],
                 actions: Mapping[str, Callable[[dict], dict]], allowed_hosts: frozenset,
                 assets: Optional[dict] = None):
        self.frames = frames
        self.state = state
        self.actions = dict(actions)
        self.allowed_hosts = allowed_hosts
        self.assets = load_assets() if assets is None else assets
        self.refused = 0

    def handle(self, method: str, target: str, headers: Mapping[str, str], body: bytes = b"") -> Response:
        headers = {k.lower(): v for k, v in headers.items()}
        problem = request_problem(method, headers, self.allowed_hosts)
        if problem:
            self.refused += 1
            return json_response(403, {"error": problem, "reason": "forbidden"})
        url = urlsplit(target)
        query = parse_qs(url.query)
        try:
            if method == "GET":
                return self._get(url.path, query)
            if method == "POST":
                return self._post(url.path, body)
            return Response(405, to_json({"error": f"method {method} not allowed"}), headers={"Allow": "GET, POST"})
        except Exception as exc:  # noqa: BLE001 — every failure becomes a JSON answer, never a traceback
            return error_response(exc)

    def _number(self, query, name: str, default: float) -> float:
        vals = query.get(name)
        if not vals:
            return default
        try:
            x = float(vals[0])
        except ValueError:
            raise InvalidInputError(f"query parameter {name} must be a number, got {vals[0]!r}") from None
        if not math.isfinite(x):
            raise InvalidInputError(f"query parameter {name} must be finite")
        return x

    def _get(self, path: str, query) -> Response:
        if path in self.assets:
            data, ctype = self.assets[path]
            return Response(200, data, ctype)
        if path == "/frame.jpg":
            got = self.frames.wait(int(self._number(query, "after", 0)), FRAME_WAIT_S)
            if got is None:
                return Response(204)
            seq, stamp, jpeg = got
            return Response(200, jpeg, "image/jpeg", {"X-Frame-Seq": str(seq), "X-Frame-Stamp": f"{stamp:.6f}"})
        if path == "/api/state":
            return json_response(200, self.state(self._number(query, "since", 0.0)))
        return json_response(404, {"error": f"no such page {path}"})

    def _post(self, path: str, body: bytes) -> Response:
        name = path[len("/api/"):] if path.startswith("/api/") else None
        if name not in self.actions:
            return json_response(404, {"error": f"no such action {path}"})
        return json_response(200, self.actions[name](parse_body(body)))


class _Handler(BaseHTTPRequestHandler):
    server_version = "origami_arm_vs-reference_tool"
    protocol_version = "HTTP/1.1"

    def _serve(self, method: str) -> None:
        length = self.headers.get("Content-Length")
        try:
            n = int(length) if length else 0
        except ValueError:
            n = -1
        if n < 0 or n > MAX_BODY:
            res = json_response(413 if n > MAX_BODY else 400, {"error": "bad Content-Length"})
            self.close_connection = True
        else:
            body = self.rfile.read(n) if n else b""
            res = self.server.app.handle(method, self.path, dict(self.headers.items()), body)
        self.send_response(res.status)
        if res.status != 204:
            self.send_header("Content-Type", res.content_type)
        self.send_header("Content-Length", str(len(res.body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Content-Security-Policy", "default-src 'self'; img-src 'self' blob:")
        for k, v in res.headers.items():
            self.send_header(k, v)
        self.end_headers()
        if res.body:
            self.wfile.write(res.body)

    def do_GET(self):  # noqa: N802 (http.server's names)
        self._serve("GET")

    def do_POST(self):  # noqa: N802
        self._serve("POST")

    def do_PUT(self):  # noqa: N802
        self._serve("PUT")

    def do_DELETE(self):  # noqa: N802
        self._serve("DELETE")

    def do_OPTIONS(self):  # noqa: N802 — a CORS preflight gets no Access-Control-* grant
        self._serve("OPTIONS")

    def log_message(self, fmt, *args):  # quiet: the node logs what matters
        pass


class ToolServer:
    """:class:`App` behind a ThreadingHTTPServer on ``address:port`` (0 = a free port)."""

    def __init__(self, app: App, address: str = "127.0.0.1", port: int = 8080):
        self.httpd = ThreadingHTTPServer((address, int(port)), _Handler)
        self.httpd.daemon_threads = True
        self.httpd.app = app
        self.thread: Optional[threading.Thread] = None

    @property
    def port(self) -> int:
        return int(self.httpd.server_address[1])

    def url(self, address: str) -> str:
        host = "127.0.0.1" if address in ("0.0.0.0", "") else (f"[{address}]" if ":" in address else address)
        return f"http://{host}:{self.port}/"

    def start(self) -> None:
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.2},
                                       name="reference_tool_http", daemon=True)
        self.thread.start()

    def stop(self) -> None:
        self.httpd.app.frames.close()
        self.httpd.shutdown()
        self.httpd.server_close()


#: reference_tool's parameters: the web server's, then the IK preview's (the generator's own).
TOOL_PARAMETERS: tuple[Param, ...] = (
    Param("address", "127.0.0.1", NOT_A_NUMBER, "address the web server binds (loopback by default)"),
    Param("http_port", 8080, DIMENSIONLESS, "web server TCP port (0 = any free port)", low=0, high=65535),
    Param("allowed_hosts", "", NOT_A_NUMBER, "comma list of extra host names the page may be reached by "
          "(e.g. a hostname when bound to 0.0.0.0)"),
    Param("image_topic", "camera/image_raw", NOT_A_NUMBER, "camera image topic"),
    Param("annotated_topic", "camera/image_annotated", NOT_A_NUMBER,
          "annotated image topic (rqt clicks on <it>_mouse_left)"),
    Param("jpeg_quality", 80, DIMENSIONLESS, "JPEG quality of the page's image stream", low=1, high=100),
    Param("service_timeout_s", 2.0, "s", "how long a button waits for its service", low=0.0),
    Param("plot_window_s", 300.0, "s", "plot samples kept", low=0.0),
    Param("tip_click_resend_s", 0.5, "s", "a tip click is sent again this often until arc_fitter answers it",
          gt=0.0, high=10.0),
    Param("tip_click_resends", 6, DIMENSIONLESS, "re-sends of an unanswered tip click before the page says "
          "arc_fitter did not answer", low=0, high=100),
    N_MODULES,
    *IK_PARAMETERS,
    *MOUNTS,
    OBSTACLES,
)
