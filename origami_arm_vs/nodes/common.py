"""What every node shares: QoS profiles, the package messages to and from plain values, time, the run loop.

QoS (README "Topics"): sensor streams (markers, arcs, features, images) use sensor-data QoS —
best effort, keep the newest few; commands and state use reliable QoS; the desired shape is
reliable + transient local so a late subscriber still gets it.
"""

from __future__ import annotations

import array
import math
import os
import signal
import sys
import time

import numpy as np
import rclpy
from rclpy.event_handler import (PublisherEventCallbacks, QoSRequestedIncompatibleQoSInfo,
                                 SubscriptionEventCallbacks)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
import origami_arm_vs_msgs.msg

from origami_arm_vs.errors import ConfigurationError, OrigamiArmError, ProtocolError
from origami_arm_vs.messages import as_dict, check
from origami_arm_vs.runtime.lifeline import watch_parent
from origami_arm_vs.parameters import NOT_A_NUMBER, OBSTACLES, Param
from origami_arm_vs.vision.marker import MarkerMount

SENSOR_QOS = qos_profile_sensor_data
RELIABLE_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10)
LATCHED_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)



def _can_be_incompatible(qos: QoSProfile) -> bool:
    """Whether a subscription with ``qos`` can be refused by some publisher: it requests reliable
    delivery or transient-local durability (a best-effort, volatile reader matches every writer;
    deadline, lifespan and liveliness stay at their defaults in this package)."""
    return (qos.reliability == ReliabilityPolicy.RELIABLE or qos.durability == DurabilityPolicy.TRANSIENT_LOCAL)


class GraphNode(Node):
    """``rclpy.node.Node`` whose publishers and subscriptions carry only the QoS-event handlers
    that can tell a user something.

    Why: rclpy gives every publisher and subscription two default event handlers (incompatible QoS,
    incompatible type), and its single-threaded executor walks each of them in Python on every
    wake-up. A node with 10 publishers and 5 subscriptions has 30 of them; they doubled the CPU
    a 100 Hz timer costs (measured: 13–16 % of a core against 9 % without; doc/design.md §5
    "Executor"). What is kept: a subscription that can be refused (reliable or transient local,
    :func:`_can_be_incompatible`) warns once per refusal, naming its topic and the offending policy;
    that is the one mistake a user's node makes silently (e.g. a best-effort ``goal_pose``). A
    publisher of ours that a user's reader refuses is reported by that reader's own handler.
    An explicit ``event_callbacks`` argument is passed through unchanged."""

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        kwargs.setdefault("event_callbacks", PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(msg_type, topic, qos_profile, **kwargs)

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        if "event_callbacks" not in kwargs:
            qos = qos_profile if isinstance(qos_profile, QoSProfile) else QoSProfile(depth=int(qos_profile))
            warn = (lambda info, t=topic: self._incompatible(t, info)) if _can_be_incompatible(qos) else None
            kwargs["event_callbacks"] = SubscriptionEventCallbacks(incompatible_qos=warn, use_default_callbacks=False)
        return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)

    def _incompatible(self, topic: str, info: QoSRequestedIncompatibleQoSInfo) -> None:
        from rclpy.qos import qos_policy_name_from_kind  # noqa: PLC0415

        self.get_logger().warn(
            f"a publisher of {topic!r} offers QoS this subscription cannot accept "
            f"({qos_policy_name_from_kind(info.last_policy_kind)}; {info.total_count} refused so far): "
            "nothing from it is received. Publish it reliable (and transient local where this node asks for it)")


def message_class(name: str):
    """The class of package message ``name`` (``"Features"``: ``origami_arm_vs_msgs/msg/Features``)."""
    cls = getattr(origami_arm_vs_msgs.msg, name, None)
    if not isinstance(cls, type):
        raise ProtocolError(f"no message {name!r} in origami_arm_vs_msgs")
    return cls


def _set_time(t: float, stamp, where: str) -> None:
    if not math.isfinite(t):
        raise ProtocolError(f"{where} must be finite, got {t}")
    s_to_stamp(t, stamp)


#: Integer field ranges. rclpy checks types and ranges on assignment only when
#: ROS_PYTHON_CHECK_FIELDS=1, so encode checks them itself.
_INT_RANGES = {f"{u}int{b}": ((0, 2**b - 1) if u else (-2**(b - 1), 2**(b - 1) - 1))
               for u in ("", "u") for b in (8, 16, 32, 64)}
_INT_RANGES["octet"] = (0, 255)


def _convert(ros_type: str, v, where: str):
    """A plain value as rclpy wants it for a field of ``ros_type`` (bools and ints exactly)."""
    base = ros_type.split("[")[0].removeprefix("sequence<").removesuffix(">")
    if isinstance(v, (str, bytes)) or v is None:
        raise ProtocolError(f"{where}: not a number or sequence of numbers: {v!r}")
    seq = ros_type.endswith("]") or ros_type.startswith("sequence<")
    if seq != (np.ndim(v) == 1):
        raise ProtocolError(f"{where}: expected {'a flat sequence' if seq else 'one value'}, got {v!r}")
    items = list(v) if seq else [v]
    if base == "boolean":
        out = [bool(x) for x in items]
    elif base == "double" or base == "float":
        out = [float(x) for x in items]
    else:
        out = [int(x) for x in items]
        if any(o != x for o, x in zip(out, items)):
            raise ProtocolError(f"{where}: {base} needs integral values, got {v!r}")
        lo, hi = _INT_RANGES.get(base, (-math.inf, math.inf))
        if any(not lo <= o <= hi for o in out):
            raise ProtocolError(f"{where}: out of the range of {base} [{lo}, {hi}], got {v!r}")
    return out if seq else out[0]


def encode(name: str, values: dict):
    """Package message ``name`` from plain values: field name → number or sequence; ``stamp`` (s,
    and an optional ``frame_id``) fill the header, a ``Time`` field takes seconds. Raises
    ProtocolError for a missing or unknown field or a value :func:`messages.check` refuses: a
    node never publishes what its subscribers would reject."""
    cls = message_class(name)
    types = cls.get_fields_and_field_types()
    names = [("stamp" if f == "header" else f) for f in types]
    optional = {"frame_id"} if "header" in types else set()
    missing = [n for n in names if n not in values]
    extra = sorted(str(k) for k in values if k not in names and k not in optional)
    if missing or extra:
        raise ProtocolError(f"{name}: missing fields {missing}, unknown fields {extra}")
    msg = cls()
    try:
        for f, ros_type in types.items():
            where = f"{name}.{f}"
            if ros_type == "std_msgs/Header":
                _set_time(float(values["stamp"]), msg.header.stamp, where + ".stamp")
                msg.header.frame_id = str(values.get("frame_id", ""))
            elif ros_type == "builtin_interfaces/Time":
                _set_time(float(values[f]), getattr(msg, f), where)
            else:
                setattr(msg, f, _convert(ros_type, values[f], where))
    except (AssertionError, TypeError, ValueError) as exc:   # int(nan); rclpy asserts only if ROS_PYTHON_CHECK_FIELDS=1
        raise ProtocolError(f"{name}: {exc}") from None
    check(msg)
    return msg


def decode(name: str, msg) -> dict:
    """A received package message as plain values (:func:`messages.as_dict`) after
    :func:`messages.check`; raises ProtocolError (nothing half-decoded) on a bad message."""
    if type(msg).__name__ != name:
        raise ProtocolError(f"expected a {name} message, got {type(msg).__name__}")
    check(msg)
    return as_dict(msg)


#: No camera image is this many px across: marker corners beyond it are garbage (and would overflow
#: the plane fit of a ShapeEstimator for good).
MAX_IMAGE_COORD_PX = 1e5
#: Printed marker sides outside this range are garbage (a 1e-300 mm side divides by zero).
MARKER_SIDE_RANGE_MM = (0.1, 1e4)


def tendon_lengths(node, msg, n_modules: int):
    """The (N, 2) tendon lengths (mm) of a sensor_msgs/JointState, or None (logged, throttled)
    when it has the wrong count or a non-finite value: a bad state is a missing one."""
    pos = np.asarray(msg.position, dtype=float)
    if pos.shape != (2 * n_modules,) or not np.all(np.isfinite(pos)):
        node.get_logger().warn(f"ignored tendon state with {pos.size} positions (or a non-finite one)",
                               throttle_duration_sec=2.0)
        return None
    return pos.reshape(n_modules, 2)


def marker_frame_problem(m: dict) -> str | None:
    """Why a decoded MarkerPoses must not reach a ShapeEstimator, or ``None`` if it may."""
    corners = np.abs(np.asarray(m["base_corners"] + m["ee_corners"], dtype=float))
    if not np.all(corners <= MAX_IMAGE_COORD_PX):
        return f"marker corners beyond {MAX_IMAGE_COORD_PX:g} px"
    lo, hi = MARKER_SIDE_RANGE_MM
    if not lo <= m["marker_side_mm"] <= hi:
        return f"marker side {m['marker_side_mm']:g} mm outside [{lo:g}, {hi:g}] mm"
    return None


def decode_or_warn(node, name: str, msg, what: str | None = None):
    """:func:`decode`, or ``None`` after a throttled warning naming the message and the problem."""
    try:
        return decode(name, msg)
    except OrigamiArmError as exc:
        # Throttled per message type (rclpy throttles per call site, and this is one call site for
        # every topic of a node: a flood on one topic would hide the warnings of all the others).
        last = node.__dict__.setdefault("_ignored_warned_at", {})
        t = time.monotonic()
        if t - last.get(name, -math.inf) >= 2.0:
            last[name] = t
            node.get_logger().warn(f"ignored a {what or name} message: {exc}")
        return None


def mounts(prm: dict) -> tuple[MarkerMount, MarkerMount]:
    """The base and end-effector marker mounts (marker → backbone point) from the shared
    parameters :data:`~origami_arm_vs.parameters.MOUNTS` declared into ``prm``."""
    return (MarkerMount(prm["base_mount_offset_mm"], prm["base_mount_angle_rad"]),
            MarkerMount(prm["ee_mount_offset_mm"], prm["ee_mount_angle_rad"]))


def obstacles(node, prm: dict):
    """The shared ``obstacle_circles_px`` (declared by :func:`declare_parameters` into ``prm``;
    unset = none) as :class:`obstacles.CircleObstacle` s; a malformed list ends the node with one
    clear line (exit 2)."""
    from origami_arm_vs.model.obstacles import circles_from_flat  # noqa: PLC0415

    try:
        return circles_from_flat(prm[OBSTACLES.name] or ())
    except OrigamiArmError as exc:
        node.get_logger().fatal(f"{OBSTACLES.name}: {exc}")
        raise SystemExit(2)


def marker_poses_values(stamp: float, side_mm: float, base, ee) -> dict:
    """MarkerPoses fields; ``base``/``ee`` are ``(MarkerPose, corners (4, 2))`` or ``None`` when the
    marker was not detected (flag false and zeros: a lost marker is explicit, never a stale pose)."""
    vals = {"stamp": stamp, "marker_side_mm": side_mm}
    for key, det in (("base", base), ("ee", ee)):
        pose, corners = det if det is not None else (None, None)
        vals[f"{key}_detected"] = det is not None
        vals[f"{key}_corners"] = tuple(np.asarray(corners, dtype=float).ravel()) if det else (0.0,) * 8
        vals[f"{key}_u"] = pose.u if det else 0.0
        vals[f"{key}_v"] = pose.v if det else 0.0
        vals[f"{key}_psi"] = pose.psi if det else 0.0
        vals[f"{key}_px_per_mm"] = pose.px_per_mm if det else 0.0
    return vals


def image_msg(fields, stamp_s: float = 0.0, frame_id: str = "", header=None):
    """A sensor_msgs/Image from :class:`image.ImageFields`, stamped ``stamp_s`` (s) in ``frame_id``,
    or carrying ``header`` as it is (an image derived from another keeps its stamp exactly)."""
    from sensor_msgs.msg import Image  # noqa: PLC0415

    msg = Image(height=fields.height, width=fields.width, encoding=fields.encoding,
                is_bigendian=fields.is_bigendian, step=fields.step)
    # array('B') is rclpy's fast path for uint8[] (a bytes object is checked element by element).
    msg.data = array.array("B", fields.data)
    if header is not None:
        msg.header = header
    else:
        s_to_stamp(stamp_s, msg.header.stamp)
        msg.header.frame_id = frame_id
    return msg


def camera_info_msg(fields, stamp_s: float, frame_id: str):
    """A sensor_msgs/CameraInfo from :class:`camera_info.CameraInfoFields`, with the image's stamp."""
    from sensor_msgs.msg import CameraInfo  # noqa: PLC0415

    msg = CameraInfo(height=fields.height, width=fields.width, distortion_model=fields.distortion_model,
                     d=list(fields.d), k=list(fields.k), r=list(fields.r), p=list(fields.p))
    s_to_stamp(stamp_s, msg.header.stamp)
    msg.header.frame_id = frame_id
    return msg


class Diagnostics:
    """A node's one status on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray), named
    ``"<node>: <what>"``: sent at once when it changes (at most every 50 ms) and every second as a
    heartbeat (:class:`origami_arm_vs.diagnostics.Report`). ``update`` is cheap: call it whenever
    the condition may have changed.

    Its 10 Hz timer sends what is due; with ``tick`` it calls ``tick()`` instead, a node's own
    health check that ends in ``update`` (one timer, not two: every timer is an executor wake-up)."""

    def __init__(self, node, what: str, period_s: float = 1.0, hardware_id: str = "", tick=None):
        from diagnostic_msgs.msg import DiagnosticArray  # noqa: PLC0415

        from origami_arm_vs.diagnostics import Report  # noqa: PLC0415

        self.node = node
        self.name = f"{node.get_name()}: {what}"
        self.hardware_id = hardware_id or node.get_name()
        self.report = Report(period_s)
        self.pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        node.create_timer(0.1, tick if tick is not None else lambda: self.update(None))

    def update(self, status) -> None:
        """Set ``status`` (:class:`~origami_arm_vs.diagnostics.Status`; ``None`` keeps the current
        one) and send it if it is due."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: PLC0415

        t = time.monotonic()
        due = self.report.set(status, t) if status is not None else self.report.due(t)
        if not due:
            return
        st = self.report.mark_sent(t)
        msg = DiagnosticStatus(level=bytes([st.level]), name=self.name, message=st.message,
                               hardware_id=self.hardware_id)
        msg.values = [KeyValue(key=k, value=v) for k, v in st.values]
        arr = DiagnosticArray(status=[msg])
        s_to_stamp(now_s(self.node), arr.header.stamp)
        self.pub.publish(arr)


def now_s(node) -> float:
    """ROS time of ``node`` in seconds (float64: sub-µs resolution at epoch times)."""
    return node.get_clock().now().nanoseconds * 1e-9


def stamp_to_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def s_to_stamp(t: float, stamp) -> None:
    sec = math.floor(t)
    stamp.sec, stamp.nanosec = int(sec), int(round((t - sec) * 1e9)) % 1_000_000_000


_INT64 = 2**63 - 1


def descriptor(p: Param) -> ParameterDescriptor:
    """The ROS descriptor of ``p``: description with the unit, and its range where it has bounds
    (rclpy enforces a range on scalars only; :func:`declare_parameters` checks array elements)."""
    unit = "" if p.unit == NOT_A_NUMBER else f" [{p.unit}]"
    d = ParameterDescriptor(description=p.description + unit, additional_constraints=p.range_text())
    # A ROS range is closed: an open lower bound (gt) is checked by declare_parameters.
    low = p.low if p.low is not None else p.gt
    if low is None and p.high is None or isinstance(p.default, (tuple, bool)) or p.default is None:
        return d
    if isinstance(p.default, int):
        d.integer_range = [IntegerRange(from_value=-_INT64 if low is None else int(low),
                                        to_value=_INT64 if p.high is None else int(p.high), step=1)]
    elif isinstance(p.default, float):
        d.floating_point_range = [FloatingPointRange(from_value=-math.inf if low is None else float(low),
                                                     to_value=math.inf if p.high is None else float(p.high), step=0.0)]
    return d


def declare_parameters(node, table) -> dict:
    """Declare every :class:`~origami_arm_vs.parameters.Param` of ``table`` on ``node`` with
    its default and :func:`descriptor`; return name → value (arrays as tuples). A value of the
    wrong type, outside its range or not among its choices ends the node: one fatal line naming
    the parameter, the value and what is allowed, and exit status 2."""
    from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,  # noqa: PLC0415
                                  ParameterUninitializedException)

    values = {}
    for p in table:
        default = list(p.default) if isinstance(p.default, tuple) else p.default
        try:
            if default is None:  # no default: a float array that may stay unset
                node.declare_parameter(p.name, Parameter.Type.DOUBLE_ARRAY, descriptor(p))
                value = node.get_parameter(p.name).value
            else:
                value = node.declare_parameter(p.name, default, descriptor(p)).value
        except ParameterUninitializedException:
            value = None
        except InvalidParameterTypeException as exc:
            hint = {"double[]": " (a list of floats: write 650.0, not 650)",
                    "double": " (write 1.0, not 1)"}.get(p.type_name, "")
            node.get_logger().fatal(f"bad parameter {p.name}: it must be a {p.type_name}{hint}: {exc}")
            raise SystemExit(2)
        except InvalidParameterValueException as exc:
            node.get_logger().fatal(f"bad parameter {p.name}: it must be {p.allowed_text()}: {exc}")
            raise SystemExit(2)
        value = tuple(value) if isinstance(value, (list, tuple, array.array)) else value
        problem = None if value is None else p.problem(value)
        if problem:
            node.get_logger().fatal(f"bad parameter: {problem}")
            raise SystemExit(2)
        values[p.name] = value
    return values


#: The executor wakes at least this often (s), so a signal's Python handler runs within this long
#: even while nothing arrives (a Python handler only runs between bytecodes, never inside rcl_wait).
WAKE_S = 0.1


#: spin()'s debug line once the node is constructed and its executor about to take callbacks.
SPINNING_LINE = "up: spinning"


class _Shutdown:
    """One shutdown request, however it comes: Ctrl-C, SIGTERM, SIGHUP or the launcher's death.

    rclpy's own signal handling is off (``SignalHandlerOptions.NO``): it shut the context down
    from its signal thread at once, so a node had no chance to zero its outputs first, a callback
    still running then published on a dead context (RCLError), and a KeyboardInterrupt raised
    wherever the main thread was could land inside rclpy's executor (once half-way through a
    Task's ``__init__``, whose ``__del__`` then printed a traceback). Here a request only raises a
    flag (a signal handler runs in the main thread between bytecodes; the lifeline calls it from
    its thread) and wakes the executor. :func:`spin` then stops taking callbacks, lets the node stop
    its outputs on the still-valid context, and tears down in the main thread.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self):
        self.requested = False
        self.executor = None

    def install(self) -> None:
        for sig in self.SIGNALS:
            signal.signal(sig, self.request)

    def request(self, *_signal) -> None:
        self.requested = True
        executor = self.executor
        if executor is not None:
            try:
                executor.wake()          # a guard condition: safe from any thread
            except Exception:  # noqa: BLE001 - the executor may be shutting down; the loop wakes anyway
                pass


#: Environment variable that picks the executor of every node (:func:`make_executor`).
EXECUTOR_ENV = "ORIGAMI_ARM_VS_EXECUTOR"


def executor_choice() -> str:
    """``"single"`` (the default) or ``"events"``, from ``ORIGAMI_ARM_VS_EXECUTOR``; raises
    :class:`ConfigurationError` for anything else."""
    choice = os.environ.get(EXECUTOR_ENV, "single")
    if choice not in ("events", "single"):
        raise ConfigurationError(f"{EXECUTOR_ENV}={choice!r}: use 'single' (the default) or 'events'")
    return choice


def make_executor(choice: str = "single", context=None):
    """The executor a node spins on: rclpy's single-threaded one, or with ``choice`` ``"events"``
    (:func:`executor_choice`) rclpy's events executor (``rclpy.experimental``, in Jazzy since rclpy
    7.1.4; the single-threaded one when it is missing). ``context``: rclpy's default one when None.

    Why the choice: the single-threaded executor rebuilds its wait set in Python on every wake-up,
    which was most of every node's CPU (py-spy on the sim graph: 55–70 % in
    ``_wait_for_ready_callbacks``); the events executor dispatches from C++ and the same graph and
    goal took half the CPU per node. It is not the default yet: with it the browser test's live
    image froze (doc/design.md §5, Executor). Both run callbacks one at a time in this thread.
    """
    from rclpy.executors import SingleThreadedExecutor  # noqa: PLC0415

    if choice == "events":
        try:
            from rclpy.experimental import EventsExecutor  # noqa: PLC0415
        except ImportError:      # an rclpy before 7.1.4
            pass
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin(node_factory, args=None, executor_kind: str | None = None) -> int:
    """Run one node until Ctrl-C, SIGTERM, SIGHUP, the launcher's death or shutdown; clean
    teardown on every path (Jazzy idiom). ``executor_kind``: ``"single"`` or ``"events"`` for this
    node whatever ``ORIGAMI_ARM_VS_EXECUTOR`` says (:func:`make_executor`).

    On a request the node's ``stop_outputs()`` (if it has one) runs before anything is destroyed:
    the servo sends one zero command, camera_capture joins its capture thread."""
    from rclpy.signals import SignalHandlerOptions  # noqa: PLC0415

    try:
        choice = executor_kind or executor_choice()
    except ConfigurationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    shutdown = _Shutdown()
    shutdown.install()
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    node = executor = None
    try:
        node = node_factory()
        executor = make_executor(choice)
        executor.add_node(node)
        shutdown.executor = executor
        if watch_parent(shutdown.request):
            node.get_logger().debug("started by the launcher: stops when the launcher dies")
        # The moment a node is up (constructed, executor ready): with --log-level <name>:=debug a
        # test or a user sees it without waiting for DDS discovery (test_node_shutdown signals then).
        node.get_logger().debug(SPINNING_LINE)
        while rclpy.ok() and not shutdown.requested:
            executor.spin_once(timeout_sec=WAKE_S)
        stop = getattr(node, "stop_outputs", None)
        if stop is not None and rclpy.ok():
            stop()
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except RuntimeError:
        # The context went down underneath a callback (e.g. camera_capture's thread ending the
        # node at the end of a file while a timer published): a clean end, not a crash. A
        # RuntimeError while the context stays up is a real one.
        if not rclpy.ok():
            return 0
        raise
    finally:
        shutdown.executor = None
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


__all__ = ["SENSOR_QOS", "RELIABLE_QOS", "LATCHED_QOS", "message_class", "encode", "decode", "decode_or_warn", "mounts",
           "obstacles", "marker_poses_values", "image_msg", "camera_info_msg", "now_s", "stamp_to_s",
           "s_to_stamp", "Diagnostics", "declare_parameters", "descriptor", "spin", "Parameter", "marker_frame_problem"]
