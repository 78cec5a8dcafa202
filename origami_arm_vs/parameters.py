"""The one home of every node parameter: name, default, unit, description and bounds (doc/design.md §7).

A parameter that configures a core dataclass is written as that field's metadata
(:func:`param`); a node's other parameters sit in a small table of :class:`Param` in the node's
core counterpart. Nodes declare them through ``nodes.common.declare_parameters``; the reference
``doc/parameters.md`` is generated from those tables by :mod:`origami_arm_vs.runtime.node_parameters`.

A leaf beside ``errors.py``: every layer writes its parameters with it, so it imports nothing of
the package but the errors (the registry of all nodes' tables lives above, in ``runtime/``).
Plain Python, no ROS import: the descriptors (range, unit) are built by the node helper.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

#: Key of the :class:`Param` in a dataclass field's metadata.
METADATA_KEY = "origami_arm_vs.param"
#: Unit of a dimensionless number, and of what is not a number at all (text, flags).
DIMENSIONLESS = "1"
NOT_A_NUMBER = "-"


@dataclass(frozen=True)
class Param:
    """One node parameter. ``default`` fixes the ROS type (bool, int, float, str or a tuple of
    one of them; ``None``: a float array with no default, declared unset). ``low``/``high`` are
    inclusive bounds on the value, or on each element of an array, ``gt`` an exclusive lower bound
    (in place of ``low``); ``choices`` the allowed strings. ``field`` names the dataclass field it
    fills, when it has one."""

    name: str
    default: Any
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    field: str | None = None
    gt: float | None = None

    def __post_init__(self):
        if not (self.name and self.unit and self.description):
            raise ValueError(f"parameter {self.name!r} needs a name, a unit and a description")
        if self.low is not None and self.gt is not None:
            raise ValueError(f"parameter {self.name!r}: give low or gt, not both")
        if isinstance(self.default, list):
            object.__setattr__(self, "default", tuple(self.default))
        if self.default is not None and self.problem(self.default):
            raise ValueError(f"parameter {self.name!r}: its default is refused: {self.problem(self.default)}")

    @property
    def type_name(self) -> str:
        """The ROS parameter type, as ``ros2 param describe`` names it."""
        if self.default is None:
            return "double[]"
        sample = self.default[0] if isinstance(self.default, tuple) else self.default
        base = {bool: "bool", int: "integer", float: "double", str: "string"}[type(sample)]
        return base + "[]" if isinstance(self.default, tuple) else base

    def problem(self, value) -> str | None:
        """Why ``value`` is refused by the bounds or choices, or ``None`` when it is allowed."""
        values = value if isinstance(value, (tuple, list)) else (value,)
        for x in values:
            if self.choices and x not in self.choices:
                return f"{self.name} must be one of {', '.join(self.choices)}, got {x!r}"
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                continue
            if ((self.low is not None and x < self.low) or (self.gt is not None and x <= self.gt)
                    or (self.high is not None and x > self.high)):
                return f"{self.name} must be {self.allowed_text()}, got {value!r}"
        return None

    def allowed_text(self) -> str:
        """What the bounds allow, as a sentence ends: ``in [0, 1] s``, ``> 0 Hz``, ``>= 1``."""
        text = self.range_text()
        unit = "" if self.unit in (DIMENSIONLESS, NOT_A_NUMBER) else f" {self.unit}"
        return (f"in {text}" if text[:1] in "[(" else text) + unit

    def range_text(self) -> str:
        """``[low, high]``, ``>= low``, ``<= high`` or ``''`` (the choices, when there are some)."""
        if self.choices:
            return " | ".join(self.choices)
        if self.gt is not None:
            return f"({self.gt:g}, {self.high:g}]" if self.high is not None else f"> {self.gt:g}"
        if self.low is not None and self.high is not None:
            return f"[{self.low:g}, {self.high:g}]"
        if self.low is not None:
            return f">= {self.low:g}"
        if self.high is not None:
            return f"<= {self.high:g}"
        return ""


def param(default, unit: str, description: str, *, low: float | None = None, high: float | None = None,
          gt: float | None = None, choices: tuple[str, ...] = (), name: str | None = None) -> Any:
    """A dataclass field with default ``default`` that is also a node parameter, named ``name``
    (default: the field's name). Use it in place of a plain default in the field's declaration."""
    meta = {METADATA_KEY: dict(unit=unit, description=description, low=low, high=high, gt=gt,
                                choices=tuple(choices), name=name)}
    return dataclasses.field(default=default, metadata=meta)


def params_of(cls) -> tuple[Param, ...]:
    """The parameters that fill the fields of dataclass ``cls``, in field order."""
    out = []
    for f in dataclasses.fields(cls):
        meta = f.metadata.get(METADATA_KEY)
        if meta is not None:
            meta = dict(meta)
            out.append(Param(name=meta.pop("name") or f.name, default=f.default, field=f.name, **meta))
    return tuple(out)


def from_parameters(cls, values: Mapping[str, Any], **fixed):
    """An instance of ``cls`` with each parameter field taken from ``values`` (by parameter name;
    arrays become tuples) and the other fields from ``fixed`` or their defaults. The dataclass
    validates itself (ConfigurationError)."""
    kwargs = {p.field: _frozen(values[p.name]) for p in params_of(cls) if p.name in values}
    return cls(**kwargs, **fixed)


def _frozen(value):
    return tuple(value) if isinstance(value, list) else value


def parameter(table: Iterable[Param], name: str) -> Param:
    """The parameter ``name`` of ``table``."""
    for p in table:
        if p.name == name:
            return p
    raise KeyError(name)


# ------------------------------------------------------------------ shared (``/**`` in params.yaml)
#: How old the tendon state may be before it counts as missing (servo_controller, reference_generator).
TENDON_STATE_TIMEOUT = Param("tendon_state_timeout_s", 0.5, "s", "tendon state older than this is missing: "
                             "the command is zero (servo) and shrinking waits (reference generator)", low=0.0)
#: The modules of the arm: one value for every node (config/params.yaml ``/**``).
N_MODULES = Param("n_modules", 2, DIMENSIONLESS, "number of modules of the arm", low=1, high=16)
#: Marker → backbone point, in each marker's own frame (vision.marker.MarkerMount).
MOUNTS = (
    Param("base_mount_offset_mm", (0.0, 0.0), "mm", "backbone point in the base marker frame (x, y)"),
    Param("base_mount_angle_rad", 0.0, "rad", "base marker x-axis minus backbone tangent"),
    Param("ee_mount_offset_mm", (-20.0, 0.0), "mm", "backbone tip in the EE marker frame (x, y)"),
    Param("ee_mount_angle_rad", 0.0, "rad", "EE marker x-axis minus backbone tangent"),
)
#: Obstacles in the image (u, v, r triples); no default: unset = no obstacles.
OBSTACLES = Param("obstacle_circles_px", None, "px",
                  "obstacles in the image as u, v, r triples; rendered by arm_simulator, avoided by the IK")
