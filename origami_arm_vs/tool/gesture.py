"""The click-to-set gesture: display → image pixels, drag → goal heading, rqt click pairs.

A page shows the camera image scaled into an element of any size (browser zoom, window size,
``object-fit: contain`` letterboxing). The browser reports where a click landed in the element's
CSS pixels together with the element's size; :class:`ImageView` maps that to source-image pixels:

    scale = min(w_disp / W, h_disp / H),   offset = ((w_disp - W scale) / 2, (h_disp - H scale) / 2)
    u = (x - offset_x) / scale,            v = (y - offset_y) / scale

(continuous coordinates: the image spans ``[0, W) x [0, H)``, pixel ``(i, j)`` covers
``[i, i + 1) x [j, j + 1)``, the same convention as OpenCV's drawing and the camera model).

A goal is a click (position ``G``) and a drag from it (heading ``psi = atan2(dv, du)`` of the drag,
doc/design.md §5 "goal_pose"). A drag shorter than :data:`MIN_DRAG_PX` (image px) has no direction and is
refused. rqt_image_view publishes bare clicks (``geometry_msgs/Point`` on
``<image topic>_mouse_left``): :class:`ClickPair` turns the first into the position and the second
into the heading.

Every coordinate is validated (finite, inside the image): bad input raises
:class:`~origami_arm_vs.errors.InvalidInputError` with the reason, never passes a NaN on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from origami_arm_vs.errors import InvalidInputError

#: A drag shorter than this (image px) gives no usable heading.
MIN_DRAG_PX = 3.0
#: Largest display element side accepted (CSS px); anything bigger is garbage input.
MAX_DISPLAY_PX = 1e5


def finite(name: str, value) -> float:
    """``value`` as a finite float, or InvalidInputError naming ``name``."""
    if isinstance(value, bool):
        raise InvalidInputError(f"{name} must be a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise InvalidInputError(f"{name} must be finite, got {value!r}")
    return x


def check_inside(u: float, v: float, width: float, height: float, what: str = "point") -> tuple[float, float]:
    """``(u, v)`` if finite and inside the ``width x height`` image, else InvalidInputError."""
    u, v = finite(f"{what} u", u), finite(f"{what} v", v)
    if not (0.0 <= u < width and 0.0 <= v < height):
        raise InvalidInputError(f"{what} ({u:.1f}, {v:.1f}) px is outside the {width:.0f}x{height:.0f} image")
    return u, v


@dataclass(frozen=True)
class ImageView:
    """An image of ``width x height`` px shown contained (aspect kept, centred) in a display box."""

    width: float
    height: float
    display_width: float
    display_height: float

    def __post_init__(self):
        for name in ("width", "height", "display_width", "display_height"):
            x = finite(name, getattr(self, name))
            if not 0.0 < x <= MAX_DISPLAY_PX:
                raise InvalidInputError(f"{name} must be in (0, {MAX_DISPLAY_PX:g}] px, got {x:g}")
            object.__setattr__(self, name, x)

    @property
    def scale(self) -> float:
        """Display px per image px."""
        return min(self.display_width / self.width, self.display_height / self.height)

    @property
    def offset(self) -> tuple[float, float]:
        k = self.scale
        return (0.5 * (self.display_width - self.width * k), 0.5 * (self.display_height - self.height * k))

    def to_image(self, x, y, what: str = "click") -> tuple[float, float]:
        """Display point (CSS px from the element's top-left) → image px; must land on the image."""
        x, y = finite(f"{what} x", x), finite(f"{what} y", y)
        ox, oy = self.offset
        k = self.scale
        return check_inside((x - ox) / k, (y - oy) / k, self.width, self.height, what)

    def to_display(self, u: float, v: float) -> tuple[float, float]:
        """Inverse of :meth:`to_image` (no inside check)."""
        ox, oy = self.offset
        k = self.scale
        return (ox + u * k, oy + v * k)


def heading(u0: float, v0: float, u1: float, v1: float, min_drag_px: float = MIN_DRAG_PX) -> float:
    """Heading (rad, ``atan2(dv, du)``) of the drag from ``(u0, v0)`` to ``(u1, v1)`` in image px."""
    du, dv = finite("drag du", u1) - finite("drag u", u0), finite("drag dv", v1) - finite("drag v", v0)
    if math.hypot(du, dv) < min_drag_px:
        raise InvalidInputError(f"drag of {math.hypot(du, dv):.1f} px is too short to give a heading "
                                f"(drag at least {min_drag_px:g} px from the goal point)")
    return math.atan2(dv, du)


def goal_from_drag(view: ImageView, x0, y0, x1, y1) -> tuple[float, float, float]:
    """``(u, v, psi)`` of a click at display ``(x0, y0)`` dragged to ``(x1, y1)``.

    The press must land on the image; the release may be outside it (only its direction counts).
    """
    u0, v0 = view.to_image(x0, y0, "goal")
    x1, y1 = finite("drag x", x1), finite("drag y", y1)
    ox, oy = view.offset
    u1, v1 = (x1 - ox) / view.scale, (y1 - oy) / view.scale
    return u0, v0, heading(u0, v0, u1, v1)


def yaw_quaternion(psi: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation about z by ``psi`` rad (msg_defs/README.md, goal_pose)."""
    psi = finite("heading", psi)
    return (0.0, 0.0, math.sin(0.5 * psi), math.cos(0.5 * psi))


class ClickPair:
    """rqt_image_view clicks: the first sets the goal position, the second its heading.

    :meth:`click` returns ``None`` after a first click and ``(u, v, psi)`` after the second; a click
    outside the image or a second click too close to the first raises InvalidInputError and
    starts over.
    """

    def __init__(self, width: float, height: float, min_drag_px: float = MIN_DRAG_PX):
        self.width, self.height = float(width), float(height)
        self.min_drag_px = float(min_drag_px)
        self.first: tuple[float, float] | None = None

    def click(self, u, v):
        try:
            first = self.first
            if first is None:
                self.first = check_inside(u, v, self.width, self.height, "click")
                return None
            self.first = None
            u1, v1 = finite("click u", u), finite("click v", v)
            return first[0], first[1], heading(first[0], first[1], u1, v1, self.min_drag_px)
        except InvalidInputError:
            self.first = None
            raise

    def reset(self) -> None:
        self.first = None
