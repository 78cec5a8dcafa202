"""The launcher: start a profile's node set, one process per node, like ``ros2 launch`` would.

The pip ROS wheels have no ``ros2 launch`` (doc/design.md §6). This console script
(``origami_arm_vs_launch``, or ``python -m origami_arm_vs.runtime.launch``) runs each node as
``<python> -m origami_arm_vs.nodes.<name> --ros-args --params-file <params> [--params-file <yours> ...]`` under
:class:`origami_arm_vs.runtime.supervisor.Supervisor`, which prefixes each output line with ``[name]``.
This module is the command line; what is started is :mod:`origami_arm_vs.runtime.profiles`, the
children's environment :mod:`origami_arm_vs.runtime.environment`.

Exit codes: 0 converged (``--until-converged``) or every node ended by itself; 1 a required node
died; 2 a usage or set-up error (unknown node name, node module not available, no params file,
no rclpy); 124 timeout; 130 Ctrl-C (SIGINT); 143 SIGTERM.

Two helper modes run as extra child processes of a launch (and work on their own against a
running graph): ``--send-goal u,v,yaw_deg`` publishes one goal on ``goal_pose`` (again while the reference
generator answers "not ready yet") and exits once it is accepted
(:mod:`origami_arm_vs.nodes.goal_sender`); ``--watch`` waits until the reference generator has
held its final reference (phase ``PHASE_HOLDING``) for 2 s, prints a one-line summary and exits 0
(:mod:`origami_arm_vs.nodes.watcher`). Only those two modes touch ROS, and their node modules are
imported only in them: importing this module, and every other launcher option, needs no ROS.
"""

from __future__ import annotations

# From the first import until _note_signal is installed, a Ctrl-C is Python's KeyboardInterrupt
# (seen once in CI: one at 0.05 s landed in `import signal` and printed a traceback). Everything up
# to the installation is inside this try, so such a Ctrl-C ends the launch quietly with 130, as one
# a moment later does; nothing has been started yet.
try:
    import signal
    import sys
except KeyboardInterrupt:
    raise SystemExit(130) from None

#: The stop signals the launcher handles (as Supervisor.run does: a closed terminal counts as Ctrl-C).
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: Stop signals that came before the supervisor's own handlers took over, in order; Supervisor.run
#: acts on them as on its own (appended by _note_signal).
_early_signals: list[int] = []


def _note_signal(signum, frame):
    # Record, never raise: Python's default KeyboardInterrupt, raised during the imports, once landed
    # in importlib's module-lock weakref callback, where it was printed ("Exception ignored in")
    # and dropped, and the launch went on as if no Ctrl-C had come (issue 13: one Ctrl-C did nothing).
    _early_signals.append(signum)   # list.append: one step, safe in a handler


def _install_note_signal() -> dict:
    """:func:`_note_signal` for the stop signals (main thread only); the handlers it replaced."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    return {sig: signal.signal(sig, _note_signal) for sig in _STOP_SIGNALS}


if __name__ == "__main__":
    # First thing, before the imports below (the launcher's first ~0.1 s): see _note_signal.
    try:
        _install_note_signal()
    except KeyboardInterrupt:
        raise SystemExit(130) from None

import argparse
import math
import os
import threading
import time
from pathlib import Path
from typing import Optional, Sequence

from origami_arm_vs.runtime.converge import HOLD_S
from origami_arm_vs.runtime.environment import build_env, modules_overlay, n_modules, resolve_params, tool_url
from origami_arm_vs.runtime.profiles import (EMULATOR_CHILD, GOAL_WAIT_S, PROFILES, WATCH_CHILD, LaunchError,
                                             build_specs, hil_setup, missing_nodes, module_available, name_list,
                                             node_module, record_spec, select_nodes)
from origami_arm_vs.runtime.supervisor import Supervisor

PROG = "origami_arm_vs_launch"
DEFAULT_CONVERGE_TIMEOUT_S = 300.0

EXIT_USAGE = 2
EXIT_NO_ROS = 3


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
    ap.add_argument("--modules", metavar="N", type=int,
                    help="modules of the arm, for every node (n_modules; default: the params files', "
                         "2 in config/params.yaml); hil: the board emulator gets 2*N channels")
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
                    help="restart these nodes when they die (bounded: 5 times each) instead of stopping the launch; "
                         "hil: tendon_emulator too (a board power cycle: it keeps its positions)")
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


def _helper(args) -> int:
    """The ``--send-goal`` / ``--watch`` modes: the only ones that import rclpy (in their node module)."""
    mode = "--send-goal" if args.send_goal is not None else "--watch"
    try:
        if args.send_goal is not None:
            from origami_arm_vs.nodes.goal_sender import send_goal_main  # noqa: PLC0415 (ROS only here)
        else:
            from origami_arm_vs.nodes.watcher import watch_main  # noqa: PLC0415 (ROS only here)
    except ImportError as exc:
        print(f"{PROG} {mode}: ROS or the node helpers are not importable: {exc}", file=sys.stderr)
        return EXIT_NO_ROS
    if args.send_goal is not None:
        return send_goal_main(args.send_goal)
    return watch_main(timeout_s=args.timeout, run_dir=args.run_dir)


def main(argv: Optional[Sequence[str]] = None) -> int:
    previous = _install_note_signal()   # the console script comes here first
    try:
        return _main(argv)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _main(argv: Optional[Sequence[str]]) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    if args.timeout is not None and not args.timeout > 0:
        return _error(f"--timeout must be > 0, got {args.timeout}")
    if args.send_goal is not None or args.watch:
        # The helpers handle signals as they always did (Python's and rclpy's defaults).
        if threading.current_thread() is threading.main_thread():
            for sig in _STOP_SIGNALS:
                signal.signal(sig, signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL)
        if _early_signals:
            return 143 if _early_signals[0] == signal.SIGTERM else 130
        return _helper(args)

    try:
        nodes = select_nodes(args.profile, args.only, args.skip)
        respawn = name_list(args.respawn)
        # The hil profile's board emulator is a child that may be restarted too (a board power cycle).
        restartable = list(nodes) + ([EMULATOR_CHILD] if args.profile == "hil" and "tendon_driver" in nodes else [])
        unknown = sorted(set(respawn) - set(restartable))
        if unknown:
            raise LaunchError(f"--respawn names node(s) not started: {', '.join(unknown)}; "
                              f"started: {', '.join(restartable)}")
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
        if args.modules is not None:
            import tempfile

            params.append(modules_overlay(args.modules, Path(tempfile.mkdtemp(prefix="origami_arm_vs_modules_"))))
        modules = n_modules(params)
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
        specs = hil_setup(specs, hil_dir, respawn_emulator=EMULATOR_CHILD in respawn, channels=2 * modules)
    sup = Supervisor(specs, env=env, log_dir=args.log_dir)
    sup.note(f"profile {args.profile}: {', '.join(nodes)}; {modules} module(s)")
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
            import webbrowser
            threading.Timer(3.0, lambda: webbrowser.open(url)).start()  # best effort; no browser is fine

    def converged():
        if sup.state(WATCH_CHILD) == "done":
            sup.note("converged")
            return 0
        return None
    try:
        return sup.run(until=converged if args.until_converged else None, timeout_s=timeout,
                       early_signals=_early_signals)
    finally:
        if hil_dir is not None:
            import shutil

            shutil.rmtree(hil_dir, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
