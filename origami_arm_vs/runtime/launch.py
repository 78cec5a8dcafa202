"""The launcher: start a profile's node set, one process per node, like ``ros2 launch`` would.

The pip ROS wheels have no ``ros2 launch`` (doc/design.md §6). This console script
(``origami_arm_vs_launch``, or ``python -m origami_arm_vs.runtime.launch``) runs each node as
``<python> -m origami_arm_vs.nodes.<name> --ros-args --params-file <params> [--params-file <yours> ...]`` under
:class:`origami_arm_vs.runtime.supervisor.Supervisor`, which prefixes each output line with ``[name]``.

Exit codes: 0 converged (``--until-converged``) or every node ended by itself; 1 a required node
died; 2 a usage or set-up error (unknown node name, node module not available, no params file,
no rclpy); 124 timeout; 130 Ctrl-C (SIGINT); 143 SIGTERM.

Two helper modes run as extra child processes of a launch (and work on their own against a
running graph): ``--send-goal u,v,yaw_deg`` publishes one goal on ``goal_pose`` (again while the reference
generator answers "not ready yet") and exits once it is accepted;
``--watch`` waits until the reference generator has held its final reference (phase
``PHASE_HOLDING``) for 2 s, prints a one-line summary and exits 0. They are the only code here
that touches ROS, and they import rclpy inside their functions: importing this module, and every
launcher option, needs no ROS.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import sys
import time
from pathlib import Path
from typing import Mapping, Optional, Sequence

from origami_arm_vs.tool.gesture import yaw_quaternion as gesture_yaw_quaternion
from origami_arm_vs.runtime.supervisor import NodeSpec, Supervisor

PACKAGE = "origami_arm_vs"
PROG = "origami_arm_vs_launch"
#: The package that holds one module (with a ``main()``) per node executable.
NODE_PACKAGE = f"{PACKAGE}.nodes"

ALL_NODES = ("camera_capture", "marker_tracker", "arc_fitter", "reference_generator",
             "servo_controller", "tendon_driver", "arm_simulator", "reference_tool")

PROFILES = {
    # Simulated camera + arm on this machine: rendered images through the real ArUco tracker
    # (arm_simulator's render_images; false = its direct marker poses, then skip marker_tracker).
    "sim": ["arm_simulator", "marker_tracker", "arc_fitter", "reference_generator", "servo_controller",
            "reference_tool"],
    # The real rig: camera and actuators attached to this machine.
    "rig": ["camera_capture", "marker_tracker", "arc_fitter", "reference_generator",
            "servo_controller", "tendon_driver", "reference_tool"],
    # Images come from elsewhere (another machine's camera node, a bag, Gazebo) on camera/image_raw,
    # commands go to any actuator on tendons/command: the processing nodes only. Marker ids, sizes
    # and mounts from a params file (config/external.yaml is the template).
    "external": ["marker_tracker", "arc_fitter", "reference_generator", "servo_controller",
                 "reference_tool"],
    # Hardware in the loop: simulated camera + arm, actuators behind the serial driver. The
    # launcher also starts the board emulator (EMULATOR_CHILD) on a private pty link, and the
    # arm simulator follows the driver's tendons/state (see hil_setup).
    "hil": ["arm_simulator", "marker_tracker", "arc_fitter", "reference_generator", "servo_controller",
            "tendon_driver"],
}
#: Profiles that must keep DDS on loopback unless told otherwise (doc/design.md §6).
LOCALHOST_PROFILES = ("sim", "hil")

#: Names of the helper children; kept apart from the node names.
GOAL_CHILD = "send_goal"
WATCH_CHILD = "converge_watch"
EMULATOR_CHILD = "tendon_emulator"
RECORD_CHILD = "recorder"

DEFAULT_CONVERGE_TIMEOUT_S = 300.0
HOLD_S = 2.0                 #: how long PHASE_HOLDING must last to count as converged
GOAL_WAIT_S = 60.0           #: how long --send-goal waits for a goal_pose subscriber
GOAL_ACK_S = 5.0             #: ... and for the reliable delivery to be acknowledged
DOMAIN_ID_MAX = 232          #: largest ROS_DOMAIN_ID valid with the default DDS port mapping

EXIT_USAGE = 2
EXIT_NO_ROS = 3


class LaunchError(Exception):
    """A usage or set-up problem: reported as one line, exit code 2."""


# --------------------------------------------------------------------------- pure helpers
def parse_goal(text: str) -> tuple[float, float, float]:
    """``"u,v,yaw_deg"`` → three finite floats."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 3:
        raise ValueError(f"goal must be u,v,yaw_deg (three numbers), got {text!r}")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"goal must be u,v,yaw_deg (three numbers), got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"goal values must be finite, got {text!r}")
    return vals  # type: ignore[return-value]


def yaw_quaternion(yaw_deg: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation about z by ``yaw_deg`` degrees (the goal_pose convention,
    :func:`origami_arm_vs.tool.gesture.yaw_quaternion`, which takes radians)."""
    return gesture_yaw_quaternion(math.radians(yaw_deg))


def _name_list(text: Optional[str]) -> list[str]:
    if text is None:
        return []
    return [n.strip() for n in text.split(",") if n.strip()]


def select_nodes(profile: str, only: Optional[str] = None, skip: Optional[str] = None) -> list[str]:
    """The nodes to start. ``only`` (comma list) replaces the profile's list and may name any
    node, also one outside the profile (e.g. reference_tool); ``skip`` removes nodes. Unknown
    names raise :class:`LaunchError` listing the valid ones."""
    if profile not in PROFILES:
        raise LaunchError(f"unknown profile {profile!r}; valid: {', '.join(PROFILES)}")
    only_names, skip_names = _name_list(only), _name_list(skip)
    for option, names in (("--only", only_names), ("--skip", skip_names)):
        unknown = [n for n in names if n not in ALL_NODES]
        if unknown:
            raise LaunchError(f"{option}: unknown node name(s) {', '.join(unknown)}; "
                              f"valid: {', '.join(ALL_NODES)}")
    if only is not None and not only_names:
        raise LaunchError(f"--only: no node names given; valid: {', '.join(ALL_NODES)}")
    nodes = list(dict.fromkeys(only_names)) if only is not None else list(PROFILES[profile])
    nodes = [n for n in nodes if n not in skip_names]
    if not nodes:
        raise LaunchError("no nodes left to start after --only/--skip")
    return nodes


def tool_url(params) -> str:
    """The reference tool's page address as the params file(s) set it (later files win; the node
    logs the address it got)."""
    import yaml

    p = {}
    for path in ([params] if isinstance(params, (str, Path)) else params):
        try:
            sect = (yaml.safe_load(Path(path).read_text()) or {}).get("reference_tool", {}) or {}
            p.update(sect.get("ros__parameters", {}) or {})
        except (OSError, yaml.YAMLError, AttributeError):
            continue
    address, port = str(p.get("address", "127.0.0.1")), int(p.get("port", 8080))
    host = "127.0.0.1" if address in ("0.0.0.0", "") else (f"[{address}]" if ":" in address else address)
    return f"http://{host}:{port}/" if port else "(a free port: see the reference_tool log line)"


def node_module(name: str) -> str:
    return f"{NODE_PACKAGE}.{name}"


def module_available(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a missing parent package raises instead of None
        return False


def missing_nodes(nodes: Sequence[str]) -> list[str]:
    return [n for n in nodes if not module_available(node_module(n))]


FASTDDS_KEY = "FASTRTPS_DEFAULT_PROFILES_FILE"   #: the variable rmw_fastrtps on Jazzy reads (not FASTDDS_...)


def _fastdds_profile(env: dict) -> str:
    """Point Fast DDS at the package's participant profile unless the user chose one.

    The default 512 KiB shared-memory segment cannot hold one 1280x720 image, so images went over
    fragmented UDP and best-effort subscribers lost most of them (README "Images over DDS").
    ``fastdds_localhost.xml`` (discovery range LOCALHOST) also keeps UDP on 127.0.0.1."""
    if env.get(FASTDDS_KEY):
        return f"{FASTDDS_KEY}={env[FASTDDS_KEY]} (set by you; kept)"
    rmw = env.get("RMW_IMPLEMENTATION", "")
    if rmw and rmw != "rmw_fastrtps_cpp":
        return f"RMW_IMPLEMENTATION={rmw}: no Fast DDS profile set"
    local = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "") == "LOCALHOST"
    path, tried = config_file("fastdds_localhost.xml" if local else "fastdds.xml")
    if path is None:
        return f"no Fast DDS profile found (tried {'; '.join(tried)}): large images may be dropped"
    env[FASTDDS_KEY] = str(path)
    return f"{FASTDDS_KEY}={path}"


def build_env(profile: str, base_env: Mapping[str, str],
              domain_id: Optional[int] = None) -> tuple[dict, list[str]]:
    """The children's environment and the notes to print about it.

    ``sim`` and ``hil`` get ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless it is already set
    (kept as it is); ``domain_id`` becomes ``ROS_DOMAIN_ID``. Python output is unbuffered, so
    node lines arrive as they are written."""
    env = dict(base_env)
    notes = []
    key = "ROS_AUTOMATIC_DISCOVERY_RANGE"
    current = env.get(key, "")
    if profile in LOCALHOST_PROFILES:
        if current:
            notes.append(f"{key}={current} (set by you; kept)")
        else:
            env[key] = "LOCALHOST"
            notes.append(f"{key}=LOCALHOST (default for the {profile} profile; "
                         "set it to override)")
    elif current:
        notes.append(f"{key}={current}")
    else:
        notes.append(f"{key} not set: DDS discovery uses its default range (SUBNET)")
    if domain_id is not None:
        if not 0 <= int(domain_id) <= DOMAIN_ID_MAX:
            raise LaunchError(f"--domain-id must be 0..{DOMAIN_ID_MAX}, got {domain_id}")
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
        notes.append(f"ROS_DOMAIN_ID={int(domain_id)}")
    elif env.get("ROS_DOMAIN_ID"):
        notes.append(f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} (from your environment)")
    else:
        notes.append("ROS_DOMAIN_ID not set (domain 0)")
    notes.append(_fastdds_profile(env))
    env["PYTHONUNBUFFERED"] = "1"
    # A source checkout run as `python -m origami_arm_vs.runtime.launch` from its top directory: let the
    # children find the package wherever their working directory is.
    root = str(Path(__file__).resolve().parents[2])
    if (Path(root) / "setup.py").is_file():
        paths = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
        if root not in paths:
            env["PYTHONPATH"] = os.pathsep.join([root] + paths)
    return env, notes


def config_file(name: str) -> tuple[Optional[Path], list[str]]:
    """``config/<name>`` of a source checkout, else of the installed share directory; the paths tried."""
    source = Path(__file__).resolve().parents[2] / "config" / name
    if source.is_file():
        return source, [str(source)]
    tried = [str(source)]
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory(PACKAGE)) / "config" / name
        if share.is_file():
            return share, tried + [str(share)]
        tried.append(str(share))
    except Exception:  # not importable, or the package is not in the ament index
        tried.append("ament_index share directory (not found)")
    return None, tried


def default_params() -> Path:
    """config/params.yaml of a source checkout, else of the installed share directory."""
    path, tried = config_file("params.yaml")
    if path is None:
        raise LaunchError("no params file found (tried " + "; ".join(tried) + "); pass --params FILE")
    return path


def resolve_params(paths) -> list[Path]:
    """The package defaults, then each ``--params`` file on top (later files win, as
    ``--params-file`` given twice does in ROS)."""
    if paths is None or isinstance(paths, (str, Path)):
        paths = [] if paths is None else [paths]
    out = [default_params()]
    for path in paths:
        p = Path(path).expanduser()
        if not p.is_file():
            raise LaunchError(f"--params: no such file: {path}")
        if p.resolve() not in out:
            out.append(p.resolve())
    return out


def build_specs(nodes: Sequence[str], params, goal: Optional[tuple] = None,
                watch: bool = False, python: str = sys.executable,
                run_dir: Optional[str] = None, respawn: Sequence[str] = ()) -> list[NodeSpec]:
    """One spec per node (``params``: a file or a list of files, later ones win), plus the helpers."""
    files = [params] if isinstance(params, (str, Path)) else list(params)
    pargs = tuple(a for f in files for a in ("--params-file", str(f)))
    specs = [NodeSpec(name=n, argv=(python, "-m", node_module(n), "--ros-args") + pargs, respawn=n in respawn)
             for n in nodes]
    if goal is not None:
        u, v, yaw = goal
        # "=" form: a negative first number must not look like an option.
        specs.append(NodeSpec(name=GOAL_CHILD, oneshot=True,
                              argv=(python, "-m", f"{PACKAGE}.runtime.launch",
                                    f"--send-goal={u!r},{v!r},{yaw!r}")))
    if watch:
        argv = (python, "-m", f"{PACKAGE}.runtime.launch", "--watch")
        if run_dir is not None:
            argv += (f"--run-dir={run_dir}",)
        specs.append(NodeSpec(name=WATCH_CHILD, oneshot=True, argv=argv))
    return specs


class HoldDetector:
    """Converged once the phase has been 'holding' for ``hold_s`` without a contrary sample."""

    def __init__(self, hold_s: float = HOLD_S):
        self.hold_s = float(hold_s)
        self.since: Optional[float] = None

    def update(self, now: float, holding: bool) -> None:
        if not holding:
            self.since = None
        elif self.since is None:
            self.since = now

    def converged(self, now: float) -> bool:
        return self.since is not None and now - self.since >= self.hold_s


# --------------------------------------------------------------------------- CLI
def _goal_arg(text):
    try:
        return parse_goal(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG,
        description="Start the origami_arm_vs nodes of a profile, one process per node "
                    "(the pip ROS wheels have no `ros2 launch`).",
        epilog="Exit codes: 0 converged / all nodes ended; 1 a required node died; 2 usage or "
               "set-up error; 124 timeout; 130 Ctrl-C; 143 SIGTERM. Profiles: "
               + "; ".join(f"{k}: {', '.join(v)}" for k, v in PROFILES.items()) + ".")
    ap.add_argument("--profile", choices=sorted(PROFILES), default="sim",
                    help="node set to start (default: sim)")
    ap.add_argument("--params", metavar="FILE", action="append",
                    help="ROS parameter file laid over the package's config/params.yaml for every "
                         "node (repeatable; later files win), e.g. config/external.yaml")
    ap.add_argument("--goal", metavar="U,V,YAW_DEG", type=_goal_arg,
                    help="publish this goal pose (pixels, degrees) once the graph is up; "
                         "use --goal=-1,... when u is negative")
    ap.add_argument("--until-converged", action="store_true",
                    help="exit 0 with a summary once the arm holds its final shape for "
                         f"{HOLD_S:g} s")
    ap.add_argument("--timeout", metavar="S", type=float,
                    help=f"stop with a non-zero exit after S seconds (default "
                         f"{DEFAULT_CONVERGE_TIMEOUT_S:g} with --until-converged, else none)")
    ap.add_argument("--only", metavar="A,B", help="start only these nodes (any node name)")
    ap.add_argument("--skip", metavar="A,B", help="do not start these nodes")
    ap.add_argument("--respawn", metavar="A,B",
                    help="restart these nodes when they die (bounded: 5 times each) instead of stopping the launch")
    ap.add_argument("--open-tool", action="store_true",
                    help="open the reference tool's page in the default browser (if there is one)")
    ap.add_argument("--log-dir", metavar="DIR", help="also write each node's output to DIR/<name>.log")
    ap.add_argument("--domain-id", metavar="N", type=int, help="ROS_DOMAIN_ID for the nodes")
    ap.add_argument("--record", metavar="DIR",
                    help="record every topic but raw images into a rosbag2 (MCAP storage) at DIR (must not "
                         "exist); plot it with `python -m origami_arm_vs.evaluation.record_plot DIR`")
    ap.add_argument("--record-images", metavar="N", type=int, default=0,
                    help="with --record: also record every N-th raw image (default 0: none)")
    helpers = ap.add_argument_group("helpers (run as children of a launch; usable on their own)")
    helpers.add_argument("--send-goal", metavar="U,V,YAW_DEG", type=_goal_arg,
                         help="publish a goal on goal_pose once the reference generator "
                              f"accepts it (at most {GOAL_WAIT_S:g} s), exit")
    ap.add_argument("--run-dir", metavar="DIR",
                    help="with --until-converged: where the summary and plots go (default runs/launch_<time>)")
    helpers.add_argument("--watch", action="store_true",
                         help="exit 0 once the reference has been holding for "
                              f"{HOLD_S:g} s (honours --timeout)")
    return ap


def _error(msg: str) -> int:
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    return EXIT_USAGE


def main(argv: Optional[Sequence[str]] = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    if args.timeout is not None and not args.timeout > 0:
        return _error(f"--timeout must be > 0, got {args.timeout}")
    if args.send_goal is not None:
        return send_goal_main(args.send_goal)
    if args.watch:
        return watch_main(timeout_s=args.timeout, run_dir=args.run_dir)

    try:
        nodes = select_nodes(args.profile, args.only, args.skip)
        respawn = _name_list(args.respawn)
        unknown = sorted(set(respawn) - set(nodes))
        if unknown:
            raise LaunchError(f"--respawn names node(s) not started: {', '.join(unknown)}; "
                              f"started: {', '.join(nodes)}")
        missing = missing_nodes(nodes)
        if missing:
            raise LaunchError(
                f"profile {args.profile}: node(s) not available yet: {', '.join(missing)} "
                f"(no module {', '.join(node_module(n) for n in missing)}); "
                "leave them out with --skip")
        if not module_available("rclpy"):
            raise LaunchError(f"rclpy is not importable by {sys.executable}; install the ROS "
                              "wheels (doc/design.md §6) or run with the Python that has them")
        params = resolve_params(args.params)
        if args.record_images < 0:
            raise LaunchError(f"--record-images must be >= 0, got {args.record_images}")
        if args.record and Path(args.record).exists():
            raise LaunchError(f"--record: {args.record} exists already; give a new directory")
        env, notes = build_env(args.profile, os.environ, args.domain_id)
    except LaunchError as exc:
        return _error(str(exc))

    timeout = args.timeout
    if timeout is None and args.until_converged:
        timeout = DEFAULT_CONVERGE_TIMEOUT_S
    run_dir = None
    if args.until_converged:
        run_dir = args.run_dir or str(Path("runs") / time.strftime("launch_%Y%m%d-%H%M%S"))
    specs = build_specs(nodes, params, goal=args.goal, watch=args.until_converged, run_dir=run_dir,
                        respawn=respawn)
    if args.record:
        specs.insert(0, record_spec(args.record, args.record_images))
    hil_dir = None
    if args.profile == "hil" and "tendon_driver" in nodes:
        import tempfile

        hil_dir = Path(tempfile.mkdtemp(prefix="origami_arm_vs_hil_"))
        specs = hil_setup(specs, hil_dir)
    sup = Supervisor(specs, env=env, log_dir=args.log_dir)
    sup.note(f"profile {args.profile}: {', '.join(nodes)}")
    sup.note("params: " + " + ".join(str(p) for p in params))
    for line in notes:
        sup.note(line)
    if args.goal is not None:
        sup.note("goal (u, v, yaw_deg) = ({:g}, {:g}, {:g})".format(*args.goal))
    if args.record:
        sup.note(f"recording into {Path(args.record).resolve()} (rosbag2, MCAP)")
    if timeout is not None:
        sup.note(f"timeout: {timeout:g} s")
    if args.log_dir:
        sup.note(f"node logs: {Path(args.log_dir).resolve()}/<name>.log")
    if "reference_tool" in nodes:
        url = tool_url(params)
        sup.note(f"reference tool: {url} (open it in a browser: click = goal, drag = heading)")
        if args.open_tool and url.startswith("http"):
            import threading
            import webbrowser
            threading.Timer(3.0, lambda: webbrowser.open(url)).start()  # best effort; no browser is fine

    def converged():
        if sup.state(WATCH_CHILD) == "done":
            sup.note("converged")
            return 0
        return None
    try:
        return sup.run(until=converged if args.until_converged else None, timeout_s=timeout)
    finally:
        if hil_dir is not None:
            import shutil

            shutil.rmtree(hil_dir, ignore_errors=True)


def record_spec(directory: str, image_every: int = 0, python: str = sys.executable) -> NodeSpec:
    """The recorder child (:mod:`origami_arm_vs.nodes.recorder`): started first, so it is
    subscribed by the time the nodes publish; on the stop signal it drains and closes the bag."""
    return NodeSpec(name=RECORD_CHILD, argv=(python, "-m", f"{NODE_PACKAGE}.recorder",
                                             f"--out={Path(directory).resolve()}", f"--image-every={int(image_every)}"))


def hil_setup(specs: Sequence[NodeSpec], directory: Path, python: str = sys.executable) -> list[NodeSpec]:
    """The hil profile's loop: tendon_driver → serial → emulator → simulated arm → camera → ….

    Starts the board emulator (``origami_arm_vs.driver.emulator``) first, with its pty linked at
    ``directory/tendon_board``, and gives every node a second parameter file (it overrides the
    first) that points tendon_driver at that link and switches arm_simulator to
    ``tendon_source: state``, so the arm follows the emulated actuators instead of its own."""
    link = directory / "tendon_board"
    overlay = directory / "hil_params.yaml"
    overlay.write_text("# written by origami_arm_vs_launch --profile hil\n"
                       f"tendon_driver:\n  ros__parameters:\n    port: {str(link)!r}\n"
                       "arm_simulator:\n  ros__parameters:\n    tendon_source: state\n")
    emulator = NodeSpec(name=EMULATOR_CHILD, argv=(python, "-m", f"{PACKAGE}.driver.emulator", "--link", str(link)))
    out = [emulator]
    for spec in specs:
        if spec.name in ALL_NODES:
            spec = NodeSpec(name=spec.name, argv=spec.argv + ("--params-file", str(overlay)),
                            respawn=spec.respawn, required=spec.required, env=spec.env,
                            max_respawns=spec.max_respawns, oneshot=spec.oneshot)
        out.append(spec)
    return out


# --------------------------------------------------------------------------- ROS helpers
def send_goal_main(goal: tuple[float, float, float], wait_s: float = GOAL_WAIT_S) -> int:
    """Publish one goal on ``goal_pose`` once the reference generator can take it.

    Waits (at most ``wait_s`` in all) for a subscriber, publishes, and reads the verdict on
    ``goal_status``: accepted → exit 0; rejected because the generator has not seen both markers
    yet (REASON_NOT_CALIBRATED) → publish again every 0.5 s; rejected for any other reason
    (unreachable, invalid) → exit 1 naming the reason. Without a ``goal_status`` publisher the
    acknowledged reliable delivery counts as success."""
    try:
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from rclpy.duration import Duration
        from rclpy.executors import ExternalShutdownException
        from origami_arm_vs_msgs.msg import GoalStatus

        from origami_arm_vs.errors import ProtocolError
        from origami_arm_vs.messages import constants
        from origami_arm_vs.nodes.common import RELIABLE_QOS, decode
    except ImportError as exc:
        print(f"{PROG} --send-goal: ROS or the node helpers are not importable: {exc}",
              file=sys.stderr)
        return EXIT_NO_ROS
    consts = constants(GoalStatus)
    reason_names = {v: k for k, v in consts.items() if k.startswith("REASON_")}
    not_ready = consts["REASON_NOT_CALIBRATED"]
    u, v, yaw = goal
    said = f"goal (u={u:g}, v={v:g}, yaw={yaw:g} deg)"
    statuses = []

    def on_status(m):
        try:
            statuses.append(decode("GoalStatus", m))
        except ProtocolError:
            pass

    def spin_for(seconds, until=lambda: False):
        end = time.monotonic() + seconds
        while rclpy.ok() and not until() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        if not rclpy.ok():  # rclpy's own SIGINT handler shut the context down
            raise KeyboardInterrupt

    rclpy.init(args=None)
    node = None
    try:
        node = rclpy.create_node("origami_arm_vs_send_goal")
        pub = node.create_publisher(PoseStamped, "goal_pose", RELIABLE_QOS)
        sub = node.create_subscription(GoalStatus, "goal_status", on_status, RELIABLE_QOS)
        deadline = time.monotonic() + wait_s
        spin_for(wait_s, lambda: pub.get_subscription_count() > 0)
        if pub.get_subscription_count() == 0:
            print(f"no subscriber on {pub.topic_name} after {wait_s:g} s; {said} not sent",
                  file=sys.stderr)
            return 1
        spin_for(2.0, lambda: sub.get_publisher_count() > 0)  # be matched before the verdict
        msg = PoseStamped()
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = float(u), float(v), 0.0
        (msg.pose.orientation.x, msg.pose.orientation.y,
         msg.pose.orientation.z, msg.pose.orientation.w) = yaw_quaternion(yaw)
        waiting_said = False
        while time.monotonic() < deadline:
            statuses.clear()
            msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)
            acked = pub.wait_for_all_acked(Duration(seconds=GOAL_ACK_S))
            if sub.get_publisher_count() == 0:
                if acked:
                    print(f"{said} delivered on {pub.topic_name} (no goal_status to confirm)")
                    return 0
                continue
            spin_for(GOAL_ACK_S, lambda: bool(statuses))
            if not statuses:
                continue
            st = statuses[-1]
            if st["accepted"]:
                print(f"{said} accepted by the reference generator", flush=True)
                return 0
            if st["reason"] != not_ready:
                print(f"{said} rejected: {reason_names.get(st['reason'], st['reason'])}",
                      file=sys.stderr)
                return 1
            if not waiting_said:
                print(f"{said}: the reference generator is not ready yet (REASON_NOT_CALIBRATED);"
                      " sending again every 0.5 s", flush=True)
                waiting_said = True
            spin_for(0.5)
        print(f"{said} not accepted within {wait_s:g} s", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    except Exception:
        if not rclpy.ok():  # SIGINT/SIGTERM invalidated the context mid-call
            return 130
        raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def convergence_summary(ref: Optional[Mapping], state: Optional[Mapping], hold_s: float,
                        since_s: float) -> str:
    """The one line ``--watch`` prints (decoded Reference and ControllerState, as dicts)."""
    parts = [f"converged: reference holding for {hold_s:g} s (from {since_s:.1f} s after the "
             "watch started)"]
    if ref is not None:
        parts.append(f"modules={ref['n_modules']} s_ref={ref['s_ref']:.1f} px "
                     f"kappa_ref={ref['kappa_ref']:.5f} 1/px")
    if state is not None:
        parts.append(f"error_s={state['error_s']:.2f} px error_kappa={state['error_kappa']:.2e} 1/px "
                     f"status={state['status']}")
    else:
        parts.append("no controller_state received")
    return "; ".join(parts)


def _write_run(run_dir: Path, streams: Mapping, last: Mapping) -> None:
    """summary.json and the per-module feature plots of a converged launch."""
    import json

    run_dir.mkdir(parents=True, exist_ok=True)
    summary = {"reference": last.get("ref"), "controller_state": last.get("state"),
               "features_received": len(streams["features"]), "references_received": len(streams["reference"])}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    try:
        from origami_arm_vs.evaluation.plots import plot_streams

        paths = plot_streams(streams["features"], streams["reference"], run_dir)
    except ImportError as exc:  # matplotlib missing: the summary is still there
        print(f"no plots ({exc})", flush=True)
        paths = []
    print(f"run folder: {run_dir.resolve()} (summary.json" + "".join(f", {p.name}" for p in paths) + ")",
          flush=True)


def watch_main(timeout_s: Optional[float] = None, hold_s: float = HOLD_S,
               run_dir: Optional[str] = None) -> int:
    """Subscribe to ``reference`` and ``controller_state``; exit 0 with a one-line summary once
    the reference phase has been ``PHASE_HOLDING`` for ``hold_s`` (wall clock). With ``run_dir``,
    also record ``features`` and ``reference`` and write ``summary.json`` and the feature plots
    there (:func:`origami_arm_vs.evaluation.plots.plot_streams`)."""
    try:
        import rclpy
        from rclpy.executors import ExternalShutdownException
        from origami_arm_vs_msgs.msg import ControllerState, Features, Reference

        from origami_arm_vs.errors import ProtocolError
        from origami_arm_vs.nodes.common import RELIABLE_QOS, SENSOR_QOS, decode
    except ImportError as exc:
        print(f"{PROG} --watch: ROS or the node helpers are not importable: {exc}", file=sys.stderr)
        return EXIT_NO_ROS
    holding = Reference.PHASE_HOLDING
    detector = HoldDetector(hold_s)
    last = {"ref": None, "state": None, "bad": 0}
    streams = {"features": [], "reference": []}
    t0 = time.monotonic()

    def on_reference(msg):
        try:
            ref = decode("Reference", msg)
        except ProtocolError as exc:  # say so once, keep watching
            if not last["bad"]:
                print(f"ignoring an undecodable reference message: {exc}", file=sys.stderr)
            last["bad"] += 1
            return
        last["ref"] = ref
        streams["reference"].append(ref)
        detector.update(time.monotonic(), ref["phase"] == holding)

    def on_features(msg):
        try:
            streams["features"].append(decode("Features", msg))
        except ProtocolError:
            pass

    def on_state(msg):
        try:
            last["state"] = decode("ControllerState", msg)
        except ProtocolError:
            pass

    rclpy.init(args=None)
    node = None
    try:
        node = rclpy.create_node("origami_arm_vs_converge_watch")
        node.create_subscription(Reference, "reference", on_reference, RELIABLE_QOS)
        node.create_subscription(ControllerState, "controller_state", on_state, RELIABLE_QOS)
        node.create_subscription(Features, "features", on_features, SENSOR_QOS)
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
            now = time.monotonic()
            if detector.converged(now):
                print(convergence_summary(last["ref"], last["state"], hold_s, detector.since - t0),
                      flush=True)
                if run_dir is not None:
                    _write_run(Path(run_dir), streams, last)
                return 0
            if timeout_s is not None and now - t0 >= timeout_s:
                print(f"not converged within {timeout_s:g} s", file=sys.stderr)
                return 124
        return 130
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
