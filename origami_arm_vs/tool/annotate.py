"""Drawing the loop's state on the camera image (the ``camera/image_annotated`` overlay for people).

:func:`draw` takes a BGR image and an :class:`Overlay` of received messages (plain dicts as
:func:`origami_arm_vs.messages.as_dict` returns them) and returns a new image with:

* the fitted arc of each module (``arcs``, ModuleArcs), one colour per module (:data:`MODULE_COLOURS`,
  module 1 orange, 2 cyan, 3 purple, 4 brown, 5 yellow), the active module thicker, frozen modules thinner;
* the desired shape (``desired``, DesiredShape) as a thin green chain, and its goal arrow;
* the current growing reference (``reference``, Reference: ``s_ref``, ``kappa_ref`` of the active
  module, drawn from the active module's fitted base) in magenta;
* the markers' outlines (``markers``, MarkerPoses);
* a preview shape (yellow when feasible, red when not) and its goal arrow, obstacles (rectangles),
  the first of a pair of rqt clicks;
* one line of text: active module, phase, feature errors (``state``, ControllerState).

Everything is optional: an overlay with nothing in it returns a plain copy. Coordinates are image
pixels; lines are drawn anti-aliased with 4 fractional bits (sub-pixel positions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import cv2
import numpy as np

from origami_arm_vs.model.arc import Arc, Pose
from origami_arm_vs.errors import OrigamiArmError

#: BGR colour of module 1, 2, ... (cycled).
MODULE_COLOURS = ((0, 140, 255), (255, 200, 0), (200, 60, 160), (30, 80, 140), (0, 220, 230))
DESIRED_COLOUR = (60, 200, 60)
REFERENCE_COLOUR = (255, 0, 255)
GOAL_COLOUR = (40, 40, 230)
MARKER_COLOUR = (0, 255, 0)
PREVIEW_OK_COLOUR = (0, 230, 255)
PREVIEW_BAD_COLOUR = (0, 0, 255)
OBSTACLE_COLOUR = (80, 80, 200)
TEXT_COLOUR = (255, 255, 255)
PHASES = ("idle", "growing", "settling", "switching", "holding", "paused")

_SHIFT = 4
_ONE = 1 << _SHIFT
ARROW_PX = 60.0


@dataclass
class Overlay:
    arcs: Optional[dict] = None
    desired: Optional[dict] = None
    reference: Optional[dict] = None
    markers: Optional[dict] = None
    state: Optional[dict] = None
    preview: Optional[Sequence[Arc]] = None
    preview_goal: Optional[tuple] = None
    preview_ok: bool = True
    obstacles: Sequence[tuple] = field(default_factory=tuple)
    pending_click: Optional[tuple] = None


def _fixed(points) -> np.ndarray:
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    pts = np.clip(pts, -1e4, 1e4)  # far outside the image: keep cv2's fixed point from overflowing
    return np.round(pts * _ONE).astype(np.int32)


def _polyline(img, points, colour, thickness: int, closed: bool = False) -> None:
    pts = _fixed(points)
    if len(pts) >= 2:
        cv2.polylines(img, [pts], closed, colour, int(thickness), cv2.LINE_AA, _SHIFT)


def _arc_points(arc: Arc, spacing: float = 3.0) -> np.ndarray:
    return arc.points(max(2, int(math.ceil(arc.s / spacing)) + 1))


def _arrow(img, u: float, v: float, psi: float, colour, length: float = ARROW_PX) -> None:
    if not all(math.isfinite(x) for x in (u, v, psi)):
        return
    tip = (u + length * math.cos(psi), v + length * math.sin(psi))
    p0, p1 = _fixed([(u, v), tip])
    cv2.arrowedLine(img, tuple(int(x) for x in p0), tuple(int(x) for x in p1), colour, 3, cv2.LINE_AA, _SHIFT, 0.25)
    cv2.circle(img, tuple(int(x) for x in p0), 6 * _ONE, colour, 2, cv2.LINE_AA, _SHIFT)


def _arcs_of(msg: dict, s_key: str, kappa_key: str) -> list[Arc]:
    """One Arc per module of a ModuleArcs / DesiredShape dict (skipping unusable entries)."""
    out = []
    for k in range(int(msg["n_modules"])):
        try:
            out.append(Arc(Pose(msg["base_u"][k], msg["base_v"][k], msg["base_psi"][k]),
                           max(float(msg[s_key][k]), 0.0), float(msg[kappa_key][k])))
        except (OrigamiArmError, IndexError):
            continue
    return out


def module_colour(k: int) -> tuple:
    return MODULE_COLOURS[k % len(MODULE_COLOURS)]


def status_line(ov: Overlay) -> str:
    parts = []
    ref = ov.reference
    if ref is not None:
        phase = PHASES[ref["phase"]] if 0 <= ref["phase"] < len(PHASES) else str(ref["phase"])
        parts.append(f"module {int(ref['active']) + 1} active, {phase}")
    elif ov.arcs is not None:
        parts.append(f"module {int(ov.arcs['active']) + 1} active")
    if ov.state is not None:
        parts.append(f"e_s = {ov.state['error_s']:+.1f} px  e_k = {ov.state['error_kappa']:+.2e} /px")
    return " | ".join(parts)


def draw(image: np.ndarray, ov: Overlay) -> np.ndarray:
    """A copy of the BGR ``image`` with the overlay drawn on it."""
    if not (isinstance(image, np.ndarray) and image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8):
        raise TypeError("draw needs an (h, w, 3) uint8 BGR array")
    img = image.copy()
    for rect in ov.obstacles:
        u0, v0, u1, v1 = rect
        _polyline(img, [(u0, v0), (u1, v0), (u1, v1), (u0, v1)], OBSTACLE_COLOUR, 2, closed=True)
    if ov.arcs is not None:
        active = int(ov.arcs["active"])
        for k, arc in enumerate(_arcs_of(ov.arcs, "s", "kappa")):
            thick = 7 if k == active else (3 if ov.arcs["frozen"][k] else 4)
            _polyline(img, _arc_points(arc), module_colour(k), thick)
    if ov.desired is not None:  # thin, on top of the fitted arcs: the two coincide once grown
        for arc in _arcs_of(ov.desired, "s_star", "kappa_star"):
            _polyline(img, _arc_points(arc), DESIRED_COLOUR, 2)
        _arrow(img, ov.desired["goal_u"], ov.desired["goal_v"], ov.desired["goal_psi"], GOAL_COLOUR)
    ref = ov.reference
    if ref is not None and ov.arcs is not None and ref["phase"] != 0:
        i = int(ref["active"])
        if i < int(ov.arcs["n_modules"]):
            try:
                base = Pose(ov.arcs["base_u"][i], ov.arcs["base_v"][i], ov.arcs["base_psi"][i])
                _polyline(img, _arc_points(Arc(base, max(ref["s_ref"], 0.0), ref["kappa_ref"])), REFERENCE_COLOUR, 2)
            except OrigamiArmError:
                pass
    if ov.markers is not None:
        for key in ("base", "ee"):
            if ov.markers[f"{key}_detected"]:
                _polyline(img, np.reshape(ov.markers[f"{key}_corners"], (4, 2)), MARKER_COLOUR, 2, closed=True)
    if ov.preview_goal is not None:
        colour = PREVIEW_OK_COLOUR if ov.preview_ok else PREVIEW_BAD_COLOUR
        for arc in ov.preview or ():
            _polyline(img, _arc_points(arc), colour, 3)
        _arrow(img, *ov.preview_goal, colour)
    if ov.pending_click is not None:
        u, v = ov.pending_click
        p = tuple(int(x) for x in _fixed([(u, v)])[0])
        cv2.circle(img, p, 8 * _ONE, GOAL_COLOUR, 2, cv2.LINE_AA, _SHIFT)
    text = status_line(ov)
    if text:
        cv2.rectangle(img, (0, 0), (min(img.shape[1], 14 + 11 * len(text)), 34), (0, 0, 0), -1)
        cv2.putText(img, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, TEXT_COLOUR, 1, cv2.LINE_AA)
    return img

