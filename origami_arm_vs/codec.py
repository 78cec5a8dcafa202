"""The package's own messages: parsed from ``msg_defs/*.msg``, carried as ``Float64MultiArray``.

A pip-installed rclpy cannot build an interface package, so each message defined in
``msg_defs/<Name>.msg`` (ROS ``.msg`` syntax, the single source of truth, doc/design.md §5) travels as a
``std_msgs/Float64MultiArray`` whose layout names every field. This module is pure Python +
numpy; node adapters copy ``(label, size, stride)`` to and from ``MultiArrayDimension``.

Layout of one message (``data_offset`` is always 0):

* ``layout.dim[0]`` = ``("origami_arm_vs/<Name>", 0, 0)`` names the message type;
* then one dim per field, in ``.msg`` order: ``(field name, element count, element count)``,
  the count being 1 for a scalar, N for ``T[N]``, the actual length for ``T[]``;
* ``data`` = every field's values, in the same order, as float64. Integers and bools are sent as
  exact integral floats; no value may be NaN or infinite.

Worked example — ``Features.msg`` (``float64 stamp``, ``uint8 active``, ``float64 s``,
``float64 kappa``, ``uint8 frames``)::

    >>> dims, data = codec_for("Features").encode(
    ...     {"stamp": 12.5, "active": 0, "s": 180.2, "kappa": 0.0031, "frames": 3})
    >>> dims
    [('origami_arm_vs/Features', 0, 0), ('stamp', 1, 1), ('active', 1, 1), ('s', 1, 1), ('kappa', 1, 1), ('frames', 1, 1)]
    >>> data
    [12.5, 0.0, 180.2, 0.0031, 3.0]
    >>> codec_for("Features").decode(dims, data)["frames"]
    3

:meth:`Codec.decode` checks the type name, every label, order and size against the ``.msg``, the
total length, finiteness and the integer ranges, and raises :class:`ProtocolError` on the first
mismatch — so a sender built from a different definition fails loudly instead of being misread.
Supported ``.msg`` syntax: comments, blank lines, constants (``uint8 NAME=3``), scalar fields and
fixed (``T[N]``) or unbounded (``T[]``) arrays of the numeric types in :data:`TYPES`. Strings,
nested types, bounded arrays, 64-bit integers and default values raise :class:`ProtocolError`.
A file whose first line starts with ``# DOC-ONLY`` only documents a standard type and is skipped.
"""

from __future__ import annotations

import functools
import math
import os
import re
import sys
import sysconfig
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from origami_arm_vs.errors import ConfigurationError, ProtocolError

PACKAGE = "origami_arm_vs"
DOC_ONLY_MARK = "# DOC-ONLY"

_F32_MAX = float(np.finfo(np.float32).max)
#: Supported field types: (python type of a decoded value, lowest, highest value).
TYPES: dict[str, tuple[type, float, float]] = {
    "float64": (float, -math.inf, math.inf),
    "float32": (float, -_F32_MAX, _F32_MAX),
    "bool": (bool, 0, 1),
    "byte": (int, 0, 255),
    "char": (int, 0, 255),
    "int8": (int, -2**7, 2**7 - 1),
    "uint8": (int, 0, 2**8 - 1),
    "int16": (int, -2**15, 2**15 - 1),
    "uint16": (int, 0, 2**16 - 1),
    "int32": (int, -2**31, 2**31 - 1),
    "uint32": (int, 0, 2**32 - 1),
}

_TYPE_RE = re.compile(r"(?P<base>[A-Za-z_][A-Za-z0-9_/]*)(?P<strbound><=\S*)?(?:\[(?P<array>[^\]]*)\])?")
_FIELD_NAME_RE = re.compile(r"[a-z](?:[a-z0-9]|_(?!_))*(?<!_)")
_CONST_NAME_RE = re.compile(r"[A-Z](?:[A-Z0-9]|_(?!_))*(?<!_)")
_MSG_NAME_RE = re.compile(r"[A-Z][A-Za-z0-9]*")


@dataclass(frozen=True)
class FieldDef:
    name: str
    type: str             #: one of :data:`TYPES`
    kind: str             #: "scalar", "fixed" (T[N]) or "variable" (T[])
    length: int | None    #: N of a fixed array, else None
    comment: str = ""     #: the trailing comment of the field's line (unit, frame)


@dataclass(frozen=True)
class MessageDef:
    name: str
    fields: tuple[FieldDef, ...]
    constants: dict[str, int | float]
    doc: str = ""         #: the comment block that opens the file


# ---------------------------------------------------------------------------------------------
# Parsing
# ---------------------------------------------------------------------------------------------

def _split_comment(line: str) -> tuple[str, str]:
    code, _, comment = line.partition("#")
    return code.strip(), comment.strip()


def _parse_type(token: str, where: str) -> tuple[str, str, int | None]:
    m = _TYPE_RE.fullmatch(token)
    if not m:
        raise ProtocolError(f"{where}: cannot parse type {token!r}")
    base, array = m["base"], m["array"]
    if base in ("string", "wstring"):
        raise ProtocolError(f"{where}: strings are not supported ({token!r}); "
                            "the Float64MultiArray carrier holds numbers only")
    if m["strbound"]:
        raise ProtocolError(f"{where}: bounded types are not supported ({token!r})")
    if base in ("int64", "uint64"):
        raise ProtocolError(f"{where}: {base} cannot be carried exactly in float64; use int32 or float64")
    if base not in TYPES:
        raise ProtocolError(f"{where}: nested or unknown type {base!r} is not supported; "
                            f"use one of {', '.join(TYPES)}")
    if array is None:
        return base, "scalar", None
    if array == "":
        return base, "variable", None
    if array.startswith("<="):
        raise ProtocolError(f"{where}: bounded arrays are not supported ({token!r}); use {base}[]")
    if not array.isdigit() or int(array) < 1:
        raise ProtocolError(f"{where}: bad array size in {token!r}")
    return base, "fixed", int(array)


def _parse_constant(ctype: str, kind: str, name: str, text: str, where: str) -> int | float:
    if kind != "scalar":
        raise ProtocolError(f"{where}: array constants are not supported")
    if not _CONST_NAME_RE.fullmatch(name):
        raise ProtocolError(f"{where}: constant name {name!r} must be UPPER_CASE")
    pytype, lo, hi = TYPES[ctype]
    try:
        if pytype is bool:
            value = {"true": 1, "false": 0, "1": 1, "0": 0}[text.lower()]
        elif pytype is int:
            value = int(text, 10)
        else:
            value = float(text)
    except (ValueError, KeyError):
        raise ProtocolError(f"{where}: constant {name}: {text!r} is not a {ctype}") from None
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ProtocolError(f"{where}: constant {name}={text} is out of the range of {ctype}")
    return value


def parse_file(path) -> MessageDef | None:
    """Parse one ``.msg`` file; ``None`` for a ``# DOC-ONLY`` file."""
    path = Path(path)
    name = path.stem
    lines = path.read_text(encoding="utf-8").splitlines()
    if lines and lines[0].startswith(DOC_ONLY_MARK):
        return None
    if not _MSG_NAME_RE.fullmatch(name):
        raise ProtocolError(f"{path}: message name {name!r} must be CamelCase")
    doc: list[str] = []
    fields: list[FieldDef] = []
    constants: dict[str, int | float] = {}
    in_header = True
    for lineno, raw in enumerate(lines, 1):
        where = f"{path}:{lineno}"
        code, comment = _split_comment(raw)
        if not code:
            if in_header:
                doc.append(comment)
            continue
        in_header = False
        first, *rest = code.split(None, 1)
        rest = rest[0] if rest else ""
        if "=" in rest:                                   # "T NAME=value" ("T" may hold "<=")
            cname, _, value = rest.partition("=")
            cname = cname.strip()
            if len(cname.split()) != 1 or not value.strip():
                raise ProtocolError(f"{where}: cannot parse constant {code!r}")
            ctype, kind, _ = _parse_type(first, where)
            if cname in constants or any(f.name == cname for f in fields):
                raise ProtocolError(f"{where}: duplicate name {cname!r}")
            constants[cname] = _parse_constant(ctype, kind, cname, value.strip(), where)
            continue
        parts = code.split()
        if len(parts) > 2:
            raise ProtocolError(f"{where}: default values are not supported ({code!r})")
        if len(parts) < 2:
            raise ProtocolError(f"{where}: expected 'type name', got {code!r}")
        ftype, kind, length = _parse_type(parts[0], where)
        fname = parts[1]
        if not _FIELD_NAME_RE.fullmatch(fname):
            raise ProtocolError(f"{where}: field name {fname!r} must be lower_snake_case")
        if fname in constants or any(f.name == fname for f in fields):
            raise ProtocolError(f"{where}: duplicate name {fname!r}")
        fields.append(FieldDef(fname, ftype, kind, length, comment))
    return MessageDef(name, tuple(fields), constants, "\n".join(doc).strip())


def _candidate_directories() -> list[Path]:
    here = Path(__file__).resolve().parent.parent      # source checkout / editable install
    found = [here / "msg_defs"] if (here / "package.xml").is_file() else []
    share = Path("share") / PACKAGE / "msg_defs"       # colcon install (ament index prefixes)
    found += [Path(p) / share for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    found += [Path(sysconfig.get_paths()["data"]) / share, Path(sys.prefix) / share]  # pip data_files
    return found


def default_directory() -> Path:
    """The ``msg_defs`` directory of this package (source checkout, colcon or pip install)."""
    candidates = _candidate_directories()
    for c in candidates:
        if c.is_dir():
            return c
    raise ConfigurationError("cannot find origami_arm_vs's msg_defs directory; looked in "
                             + ", ".join(str(c) for c in candidates))


def load_definitions(directory=None) -> dict[str, MessageDef]:
    """Every message defined in ``directory`` (default: :func:`default_directory`), by name."""
    directory = Path(directory) if directory is not None else default_directory()
    if not directory.is_dir():
        raise ConfigurationError(f"message definition directory {directory} does not exist")
    defs = {}
    for path in sorted(directory.glob("*.msg")):
        mdef = parse_file(path)
        if mdef is not None:
            defs[mdef.name] = mdef
    return defs


# ---------------------------------------------------------------------------------------------
# Codec
# ---------------------------------------------------------------------------------------------

def _dim(d, i: int) -> tuple[str, int, int]:
    """A layout dim as ``(label, size, stride)``: a 3-tuple or a ``MultiArrayDimension``-like."""
    try:
        label, size, stride = (d.label, d.size, d.stride) if hasattr(d, "label") else d
    except (TypeError, ValueError):
        raise ProtocolError(f"layout dim {i} is not (label, size, stride): {d!r}") from None
    if not (isinstance(label, str) and all(isinstance(x, (int, np.integer)) and not isinstance(x, bool)
                                           and x >= 0 for x in (size, stride))):
        raise ProtocolError(f"layout dim {i} is not (label, size, stride): {d!r}")
    return label, int(size), int(stride)


class Codec:
    """Encodes and decodes one message type of :func:`load_definitions`."""

    def __init__(self, mdef: MessageDef):
        self.definition = mdef
        self.name = mdef.name
        self.label = f"{PACKAGE}/{mdef.name}"
        self.fields = mdef.fields
        self.constants = MappingProxyType(dict(mdef.constants))

    def __repr__(self):
        return f"Codec({self.label})"

    def _check(self, f: FieldDef, x: np.ndarray, what: str) -> None:
        where = f"{self.name}.{f.name} ({what})"
        if not np.all(np.isfinite(x)):
            raise ProtocolError(f"{where}: value must be finite, got {x.tolist()}")
        pytype, lo, hi = TYPES[f.type]
        if pytype is not float and not np.all(x == np.round(x)):
            raise ProtocolError(f"{where}: {f.type} needs integral values, got {x.tolist()}")
        if not np.all((x >= lo) & (x <= hi)):
            raise ProtocolError(f"{where}: value out of the range of {f.type} [{lo}, {hi}], got {x.tolist()}")

    def encode(self, values: Mapping) -> tuple[list[tuple[str, int, int]], list[float]]:
        """``values`` (field name → number or sequence) → ``(layout dims, data)``; see module doc."""
        if not isinstance(values, Mapping):
            raise ProtocolError(f"{self.name}: values must be a mapping of field names, "
                                f"got {type(values).__name__}")
        names = [f.name for f in self.fields]
        missing = [n for n in names if n not in values]
        extra = sorted(str(k) for k in values if k not in names)
        if missing or extra:
            raise ProtocolError(f"{self.name}: missing fields {missing}, unknown fields {extra}")
        dims, data = [(self.label, 0, 0)], []
        for f in self.fields:
            v, where = values[f.name], f"{self.name}.{f.name} (encode)"
            try:
                if v is None or isinstance(v, (str, bytes)):
                    raise TypeError
                x = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                raise ProtocolError(f"{where}: not a number or sequence of numbers: {v!r}") from None
            if f.kind == "scalar" and x.ndim != 0:
                raise ProtocolError(f"{where}: expected one {f.type}, got shape {x.shape}")
            if f.kind != "scalar" and x.ndim != 1:
                raise ProtocolError(f"{where}: expected a flat sequence, got shape {x.shape}")
            x = x.reshape(-1)
            if f.kind == "fixed" and x.size != f.length:
                raise ProtocolError(f"{where}: expected {f.length} values, got {x.size}")
            self._check(f, x, "encode")
            dims.append((f.name, int(x.size), int(x.size)))
            data.extend(float(e) for e in x)
        return dims, data

    def decode(self, dims, data, *, data_offset: int = 0) -> dict:
        """``(layout dims, data)`` → field name → value (int/bool/float; arrays as tuples).

        ``dims`` may be ``(label, size, stride)`` tuples or ``MultiArrayDimension`` objects; pass
        ``layout.data_offset`` as ``data_offset`` (it must be 0). Raises :class:`ProtocolError` on
        any mismatch with the ``.msg``; never returns a partial result.
        """
        if data_offset != 0:
            raise ProtocolError(f"{self.name}: layout.data_offset must be 0, got {data_offset!r}")
        dims = [_dim(d, i) for i, d in enumerate(dims)]
        if not dims:
            raise ProtocolError(f"expected a {self.label} message, got an empty layout")
        label, size, stride = dims[0]
        if label != self.label:
            got = (f"a {label} message" if label.startswith(PACKAGE + "/")
                   else f"a layout that does not name an {PACKAGE} message (dim 0 is {label!r})")
            raise ProtocolError(f"expected a {self.label} message, got {got}")
        if (size, stride) != (0, 0):
            raise ProtocolError(f"{self.name}: dim 0 must have size 0 and stride 0, got {size}, {stride}")
        body = dims[1:]
        for i, f in enumerate(self.fields):
            if i >= len(body):
                raise ProtocolError(f"{self.name}: layout ends before field {f.name!r} "
                                    f"(sender's definition differs from {self.name}.msg)")
            label, size, stride = body[i]
            if label != f.name:
                raise ProtocolError(f"{self.name}: field {i} is {label!r} in the layout but {f.name!r} "
                                    f"in {self.name}.msg (sender's definition differs)")
            want = 1 if f.kind == "scalar" else f.length
            if want is not None and size != want:
                raise ProtocolError(f"{self.name}.{f.name}: size {size} in the layout, "
                                    f"{want} in {self.name}.msg")
            if stride != size:
                raise ProtocolError(f"{self.name}.{f.name}: stride {stride} must equal size {size}")
        if len(body) > len(self.fields):
            extra = [d[0] for d in body[len(self.fields):]]
            raise ProtocolError(f"{self.name}: layout has extra fields {extra} "
                                f"(sender's definition differs from {self.name}.msg)")
        try:
            x = np.asarray(data, dtype=float)
        except (TypeError, ValueError):
            raise ProtocolError(f"{self.name}: data is not a sequence of numbers") from None
        total = sum(d[1] for d in body)
        if x.ndim != 1 or x.size != total:
            raise ProtocolError(f"{self.name}: data has {x.size} values, the layout {total}")
        out, offset = {}, 0
        for f, (_, size, _) in zip(self.fields, body):
            chunk = x[offset:offset + size]
            offset += size
            self._check(f, chunk, "decode")
            pytype = TYPES[f.type][0]
            values = tuple(pytype(int(e)) if pytype is not float else float(e) for e in chunk)
            out[f.name] = values[0] if f.kind == "scalar" else values
        return out


@functools.lru_cache(maxsize=1)
def _default_definitions() -> dict[str, MessageDef]:
    return load_definitions()


@functools.lru_cache(maxsize=None)
def codec_for(name: str) -> Codec:
    """The codec of message ``name`` (``"Features"`` or ``"origami_arm_vs/Features"``) of msg_defs/."""
    short = name[len(PACKAGE) + 1:] if name.startswith(PACKAGE + "/") else name
    defs = _default_definitions()
    if short not in defs:
        raise ProtocolError(f"no message {name!r} in msg_defs; known: {sorted(defs)}")
    return Codec(defs[short])
