"""Every node's parameter table in one registry, and the reference page made from it.

    python -m origami_arm_vs.runtime.node_parameters --markdown > doc/parameters.md

The tables themselves live beside the core settings they feed (:mod:`origami_arm_vs.parameters`);
this module only collects them, so it may import every layer.
"""

from __future__ import annotations

import math
import sys
from typing import Iterable, Mapping

from origami_arm_vs.parameters import MOUNTS, N_MODULES, OBSTACLES, Param


def node_parameters() -> dict[str, tuple[Param, ...]]:
    """Every node's parameters, in declaration order (imports the core counterparts on demand)."""
    from origami_arm_vs.control.sequencer import GENERATOR_PARAMETERS  # noqa: PLC0415
    from origami_arm_vs.control.servo import SERVO_NODE_PARAMETERS  # noqa: PLC0415
    from origami_arm_vs.driver.serial_link import DRIVER_PARAMETERS  # noqa: PLC0415
    from origami_arm_vs.sim.simulator import SIMULATOR_PARAMETERS  # noqa: PLC0415
    from origami_arm_vs.tool.server import TOOL_PARAMETERS  # noqa: PLC0415
    from origami_arm_vs.vision.aruco import TRACKER_PARAMETERS  # noqa: PLC0415
    from origami_arm_vs.vision.capture import CAPTURE_PARAMETERS  # noqa: PLC0415
    from origami_arm_vs.vision.shape import FITTER_PARAMETERS  # noqa: PLC0415

    return {"arm_simulator": SIMULATOR_PARAMETERS, "camera_capture": CAPTURE_PARAMETERS,
            "marker_tracker": TRACKER_PARAMETERS, "arc_fitter": FITTER_PARAMETERS,
            "reference_generator": GENERATOR_PARAMETERS, "servo_controller": SERVO_NODE_PARAMETERS,
            "tendon_driver": DRIVER_PARAMETERS, "reference_tool": TOOL_PARAMETERS}


def _value_text(value) -> str:
    if value is None:
        return "unset"
    if isinstance(value, tuple):
        return "[" + ", ".join(_value_text(x) for x in value) + "]"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return repr(value)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def markdown(nodes: Mapping[str, Iterable[Param]] | None = None) -> str:
    """The parameter reference (doc/parameters.md), one table per node."""
    nodes = node_parameters() if nodes is None else nodes
    shared = {N_MODULES.name, OBSTACLES.name, *(m.name for m in MOUNTS)}
    lines = ["# Parameters", "",
             "Generated from the parameters' one home (`origami_arm_vs/parameters.py` and the",
             "core dataclasses it collects) by `python -m origami_arm_vs.runtime.node_parameters --markdown",
             "> doc/parameters.md`; a test fails when this page is out of date. Edit the home, not this page.",
             "",
             "`config/params.yaml` sets only what differs from these defaults, plus the geometry every",
             "node shares in its `/**` section (marked *shared* below). `ros2 param describe <node> <name>`",
             "shows the same description, unit and range. A value outside its range is refused at start",
             "(the node logs which and exits with status 2).", ""]
    for node, table in nodes.items():
        lines += [f"## {node}", "", "| name | type | default | unit | range | description |",
                  "|---|---|---|---|---|---|"]
        for p in table:
            desc = p.description + (" (*shared*)" if p.name in shared else "")
            lines.append(f"| `{p.name}` | {p.type_name} | {_cell(_value_text(p.default))} | {_cell(p.unit)} | "
                         f"{_cell(p.range_text())} | {_cell(desc)} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv != ["--markdown"]:
        print("usage: python -m origami_arm_vs.runtime.node_parameters --markdown > doc/parameters.md", file=sys.stderr)
        return 2
    sys.stdout.write(markdown())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
