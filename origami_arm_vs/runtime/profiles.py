"""What a launch starts: the node sets of the profiles, one child spec per node, and the helpers.

A profile is a set of nodes (doc/design.md §5, §6); :func:`select_nodes` applies ``--only`` and
``--skip``, :func:`build_specs` turns the nodes into :class:`~origami_arm_vs.runtime.supervisor.NodeSpec`
children (each node ``python -m origami_arm_vs.nodes.<name> --ros-args --params-file …``) plus the
helper children (goal sender, convergence watcher, recorder, and for ``hil`` the board emulator).
No ROS is needed to import or use this module.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Optional, Sequence

from origami_arm_vs.runtime.supervisor import NodeSpec

PACKAGE = "origami_arm_vs"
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

GOAL_WAIT_S = 60.0           #: how long --send-goal waits for a goal_pose subscriber
GOAL_ACK_S = 5.0             #: ... and for the reliable delivery to be acknowledged


class LaunchError(Exception):
    """A usage or set-up problem: reported as one line, exit code 2."""


def name_list(text: Optional[str]) -> list[str]:
    """The names of a comma list option (``"a, b,"`` → ``["a", "b"]``; None → none)."""
    if text is None:
        return []
    return [n.strip() for n in text.split(",") if n.strip()]


def select_nodes(profile: str, only: Optional[str] = None, skip: Optional[str] = None) -> list[str]:
    """The nodes to start. ``only`` (comma list) replaces the profile's list and may name any
    node, also one outside the profile (e.g. reference_tool); ``skip`` removes nodes. Unknown
    names raise :class:`LaunchError` listing the valid ones."""
    if profile not in PROFILES:
        raise LaunchError(f"unknown profile {profile!r}; valid: {', '.join(PROFILES)}")
    only_names, skip_names = name_list(only), name_list(skip)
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


def node_module(name: str) -> str:
    return f"{NODE_PACKAGE}.{name}"


def module_available(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a missing parent package raises instead of None
        return False


def missing_nodes(nodes: Sequence[str]) -> list[str]:
    return [n for n in nodes if not module_available(node_module(n))]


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


def record_spec(directory: str, image_every: int = 0, python: str = sys.executable) -> NodeSpec:
    """The recorder child (:mod:`origami_arm_vs.nodes.recorder`): started first, so it is
    subscribed by the time the nodes publish; on the stop signal it drains and closes the bag."""
    return NodeSpec(name=RECORD_CHILD, argv=(python, "-m", f"{NODE_PACKAGE}.recorder",
                                             f"--out={Path(directory).resolve()}", f"--image-every={int(image_every)}"))


def hil_setup(specs: Sequence[NodeSpec], directory: Path, python: str = sys.executable,
              respawn_emulator: bool = False, channels: int = 4) -> list[NodeSpec]:
    """The hil profile's loop: tendon_driver → serial → emulator → simulated arm → camera → ….

    Starts the board emulator (``origami_arm_vs.driver.emulator``) first, with its pty linked at
    ``directory/tendon_board``, and gives every node a second parameter file (it overrides the
    first) that points tendon_driver at that link and switches arm_simulator to
    ``tendon_source: state``, so the arm follows the emulated actuators instead of its own. The
    emulator keeps its motor positions in ``directory/tendon_board_state.json`` (absolute encoders),
    so one restarted (``respawn_emulator``: a board power cycle) finds the tendons where they were:
    the simulated arm follows those lengths and must not jump. ``channels``: the emulated board's
    motor count, 2 per module (the launcher's n_modules)."""
    link = directory / "tendon_board"
    overlay = directory / "hil_params.yaml"
    overlay.write_text("# written by origami_arm_vs_launch --profile hil\n"
                       f"tendon_driver:\n  ros__parameters:\n    serial_port: {str(link)!r}\n"
                       "arm_simulator:\n  ros__parameters:\n    tendon_source: state\n")
    emulator = NodeSpec(name=EMULATOR_CHILD, argv=(python, "-m", f"{PACKAGE}.driver.emulator", "--link", str(link),
                                                   "--state-file", str(directory / "tendon_board_state.json"),
                                                   "--channels", str(int(channels))),
                        respawn=respawn_emulator, stop_last=True)
    out = [emulator]
    for spec in specs:
        if spec.name in ALL_NODES:
            spec = NodeSpec(name=spec.name, argv=spec.argv + ("--params-file", str(overlay)),
                            respawn=spec.respawn, required=spec.required, env=spec.env,
                            max_respawns=spec.max_respawns, oneshot=spec.oneshot, stop_last=spec.stop_last)
        out.append(spec)
    return out
