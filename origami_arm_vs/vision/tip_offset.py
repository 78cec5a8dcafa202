"""The tip-offset calibration on disk (paper §III-A): clicked once, kept across restarts.

File format (YAML, human-readable so a lab can inspect or edit it)::

    # origami_arm_vs tip-offset calibration
    format: 1
    tip_offsets:             # per module except the last: its tip in the EE marker frame (mm)
      - {module: 1, x_mm: -99.9, y_mm: -0.4}
    marker_side_mm: 30.0     # the EE marker the offset was measured with
    created: 2026-12-13T13:05:00Z

Module numbers in the file are 1-based, as users count them; in code they are 0-based.
A file that is missing, unreadable, of another format or for another marker size is a
:class:`~origami_arm_vs.errors.CalibrationError` with a message that says what to do.
"""

from __future__ import annotations

import datetime
import math
import os
import pathlib
import tempfile
from typing import Sequence

from origami_arm_vs.errors import CalibrationError
from origami_arm_vs.vision.shape import TipOffset

FORMAT = 1


def save_tip_offsets(path, offsets: Sequence[TipOffset], marker_side_mm: float) -> pathlib.Path:
    """Write the calibration atomically (a crash mid-write never leaves half a file)."""
    import yaml

    path = pathlib.Path(path).expanduser()
    doc = {
        "format": FORMAT,
        "tip_offsets": [{"module": o.module + 1, "x_mm": float(o.offset_mm[0]), "y_mm": float(o.offset_mm[1])}
                        for o in sorted(offsets, key=lambda o: o.module)],
        "marker_side_mm": float(marker_side_mm),
        "created": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write("# origami_arm_vs tip-offset calibration\n")
            yaml.safe_dump(doc, f, sort_keys=False)
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_tip_offsets(path, marker_side_mm: float | None = None) -> list[TipOffset]:
    """Read a calibration written by :func:`save_tip_offsets`."""
    import yaml

    path = pathlib.Path(path).expanduser()
    redo = ("click module 1's tip again (then each later module's, in order) with the arm fully shrunk "
            "to write a new one")
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise CalibrationError(f"no tip-offset calibration at {path}: {redo}") from None
    except (OSError, yaml.YAMLError) as exc:
        raise CalibrationError(f"tip-offset calibration {path} is unreadable ({exc}): {redo}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CalibrationError(f"{path} is not a format-{FORMAT} tip-offset calibration: {redo}")
    side = doc.get("marker_side_mm")
    if marker_side_mm is not None and not (isinstance(side, (int, float))
                                           and math.isclose(side, marker_side_mm, rel_tol=1e-6)):
        raise CalibrationError(f"{path} was measured with a {side} mm marker, this one is {marker_side_mm} mm: {redo}")
    out = []
    try:
        for item in doc["tip_offsets"]:
            m = int(item["module"])
            if m < 1:
                raise ValueError(f"module {m}")
            out.append(TipOffset(m - 1, (float(item["x_mm"]), float(item["y_mm"]))))
    except (KeyError, TypeError, ValueError) as exc:
        raise CalibrationError(f"{path} has a malformed tip_offsets entry ({exc}): {redo}") from None
    if not out:
        raise CalibrationError(f"{path} holds no tip offsets: {redo}")
    return out
