"""msg_defs/*.msg and the Float64MultiArray codec (doc/design.md §5 "Message contract")."""
import dataclasses
import doctest
import math
import pathlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from origami_arm_vs import codec as C
from origami_arm_vs.errors import ConfigurationError, ProtocolError, UnreachableGoalError

MSG_DIR = pathlib.Path(__file__).resolve().parents[1] / "msg_defs"
DEFS = C.load_definitions(MSG_DIR)
NAMES = sorted(DEFS)
EXPECTED = {"MarkerPoses", "ModuleArcs", "Features", "Reference", "DesiredShape",
            "ControllerState", "GoalStatus"}


# --- value generators ------------------------------------------------------------------------

def element_strategy(ftype):
    pytype, lo, hi = C.TYPES[ftype]
    if pytype is bool:
        return st.booleans()
    if pytype is int:
        return st.integers(int(lo), int(hi))
    if ftype == "float32":
        return st.floats(width=32, allow_nan=False, allow_infinity=False)
    return st.floats(allow_nan=False, allow_infinity=False)


def field_strategy(f):
    el = element_strategy(f.type)
    if f.kind == "scalar":
        return el
    if f.kind == "fixed":
        return st.lists(el, min_size=f.length, max_size=f.length)
    return st.lists(el, min_size=0, max_size=6)


def values_strategy(mdef):
    return st.fixed_dictionaries({f.name: field_strategy(f) for f in mdef.fields})


def example_values(mdef, n=2):
    """Deterministic valid values: distinct floats, in-range integers, n elements per T[]."""
    out = {}
    for i, f in enumerate(mdef.fields):
        pytype, lo, hi = C.TYPES[f.type]
        el = (lambda j: True) if pytype is bool else (lambda j: 1 + j) if pytype is int else (lambda j: 0.25 + i + j / 8)
        out[f.name] = el(0) if f.kind == "scalar" else [el(j) for j in range(f.length or n)]
    return out


def normalised(mdef, values):
    """What decode must return for ``values``: typed scalars, arrays as tuples."""
    out = {}
    for f in mdef.fields:
        pytype = C.TYPES[f.type][0]
        v = values[f.name]
        out[f.name] = pytype(v) if f.kind == "scalar" else tuple(pytype(x) for x in v)
    return out


# --- the definitions -------------------------------------------------------------------------

def test_all_messages_are_defined_and_found_by_default():
    assert EXPECTED <= set(DEFS)
    assert C.default_directory().resolve() == MSG_DIR.resolve()
    assert set(C.load_definitions()) == set(DEFS)
    assert C.codec_for("Features") is C.codec_for("Features")                 # cached
    assert C.codec_for("origami_arm_vs/Features").name == "Features"
    with pytest.raises(ProtocolError, match="NoSuchMessage"):
        C.codec_for("NoSuchMessage")


def test_doc_only_goal_pose_is_skipped():
    path = MSG_DIR / "GoalPose.msg"
    assert path.read_text().splitlines()[0].startswith("# DOC-ONLY")
    assert "PoseStamped" in path.read_text()
    assert "GoalPose" not in DEFS
    assert C.parse_file(path) is None


@pytest.mark.parametrize("name", NAMES)
def test_every_message_is_documented(name):
    mdef = DEFS[name]
    assert "Topic:" in mdef.doc and "Carrier:" in mdef.doc, f"{name}.msg must say its topic and carrier"
    undocumented = [f.name for f in mdef.fields if not f.comment]
    assert not undocumented, f"{name}.msg: fields without a unit/frame comment: {undocumented}"
    assert mdef.fields[0].name == "stamp" and mdef.fields[0].type == "float64"


def test_constants_are_parsed():
    assert C.codec_for("Reference").constants == {
        "PHASE_IDLE": 0, "PHASE_GROWING": 1, "PHASE_SETTLING": 2, "PHASE_SWITCHING": 3,
        "PHASE_HOLDING": 4, "PHASE_PAUSED": 5}
    assert C.codec_for("ControllerState").constants == {
        "STATUS_OK": 0, "STATUS_STALE": 1, "STATUS_INVALID": 2, "STATUS_NO_TENDON_STATE": 3,
        "STATUS_INACTIVE": 4, "STATUS_HOLD": 5, "STATUS_SWITCHING": 6, "STATUS_STOPPED": 7}
    assert C.codec_for("GoalStatus").constants == {
        "REASON_NONE": 0, "REASON_TOO_FAR": 1, "REASON_TOO_CLOSE": 2, "REASON_BENDING_LIMIT": 3,
        "REASON_BLOCKED_BY_OBSTACLE": 4, "REASON_INVALID_GOAL": 5, "REASON_NOT_CALIBRATED": 6}
    with pytest.raises(TypeError):
        C.codec_for("Reference").constants["PHASE_IDLE"] = 7                   # read-only


def test_enums_cover_the_core_names():
    reasons = C.codec_for("GoalStatus").constants
    for r in UnreachableGoalError.REASONS:
        assert f"REASON_{r.upper()}" in reasons
    statuses = C.codec_for("ControllerState").constants
    for s in ("ok", "stale", "invalid", "no_tendon_state", "inactive", "hold"):   # servo.py statuses
        assert f"STATUS_{s.upper()}" in statuses


def test_shapes_of_the_contract():
    f = {m: {x.name: x for x in DEFS[m].fields} for m in NAMES}
    assert (f["MarkerPoses"]["base_corners"].kind, f["MarkerPoses"]["base_corners"].length) == ("fixed", 8)
    assert (f["ControllerState"]["jacobian"].kind, f["ControllerState"]["jacobian"].length) == ("fixed", 4)
    assert f["ControllerState"]["saturated"].type == "uint8" and f["ControllerState"]["saturated"].length == 2
    assert all(f["ModuleArcs"][n].kind == "variable" for n in ("base_u", "base_v", "base_psi", "s", "kappa", "frozen"))
    assert [x.name for x in DEFS["Features"].fields] == ["stamp", "active", "s", "kappa", "frames"]


def test_docstring_example():
    result = doctest.testmod(C)
    assert result.attempted > 0 and result.failed == 0


# --- round trips -----------------------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=60)
@given(data=st.data())
def test_round_trip_every_message(name, data):
    mdef = DEFS[name]
    codec = C.Codec(mdef)
    values = data.draw(values_strategy(mdef))
    dims, flat = codec.encode(values)
    assert dims[0] == (f"origami_arm_vs/{name}", 0, 0)
    assert [d[0] for d in dims[1:]] == [f.name for f in mdef.fields]
    assert all(size == stride for _, size, stride in dims)
    assert len(flat) == sum(d[1] for d in dims) and all(type(x) is float for x in flat)
    out = codec.decode(dims, flat)
    assert out == normalised(mdef, values)
    for f in mdef.fields:
        vals = (out[f.name],) if f.kind == "scalar" else out[f.name]
        assert all(type(v) is C.TYPES[f.type][0] for v in vals), f.name


def test_encode_takes_numpy_values():
    codec = C.codec_for("ControllerState")
    values = example_values(codec.definition)
    values.update(jacobian=np.array([[1.2, -0.4], [3e-4, -2e-3]]).ravel(), saturated=np.array([True, False]),
                  at_limit=np.zeros(2, dtype=bool), status=np.uint8(5), error_s=np.float64(-2.5))
    out = codec.decode(*codec.encode(values))
    assert out["jacobian"] == (1.2, -0.4, 3e-4, -2e-3)
    assert out["saturated"] == (1, 0) and out["at_limit"] == (0, 0)
    assert out["status"] == codec.constants["STATUS_HOLD"] and type(out["status"]) is int
    assert out["error_s"] == -2.5


def test_variable_arrays_keep_their_length():
    codec = C.codec_for("ModuleArcs")
    values = example_values(codec.definition, n=3)
    values["n_modules"] = 3
    dims, data = codec.encode(values)
    assert dict((d[0], d[1]) for d in dims)["kappa"] == 3
    assert codec.decode(dims, data)["frozen"] == (1, 2, 3)
    empty = {k: ([] if isinstance(v, list) else v) for k, v in values.items()}
    assert codec.decode(*codec.encode(empty))["s"] == ()


# --- a sender whose definition differs from msg_defs ------------------------------------------

def _variants(mdef):
    fl = list(mdef.fields)
    extra = C.FieldDef("extra_field", "float64", "scalar", None, "px")
    yield "appended", fl + [extra], "extra_field"
    yield "inserted", fl[:1] + [extra] + fl[1:], "extra_field"
    yield "dropped last", fl[:-1], fl[-1].name
    yield "renamed", fl[:1] + [dataclasses.replace(fl[1], name=fl[1].name + "_x")] + fl[2:], fl[1].name
    yield "swapped", fl[:1] + [fl[2], fl[1]] + fl[3:], fl[1].name
    for f in fl:
        if f.kind == "fixed":
            i = fl.index(f)
            yield "resized", fl[:i] + [dataclasses.replace(f, length=f.length + 1)] + fl[i + 1:], f.name


@pytest.mark.parametrize("name", NAMES)
def test_a_different_definition_is_rejected(name):
    real = C.Codec(DEFS[name])
    n = 0
    for what, fields, culprit in _variants(DEFS[name]):
        other = C.Codec(dataclasses.replace(DEFS[name], fields=tuple(fields)))
        dims, data = other.encode(example_values(other.definition))
        result = None
        with pytest.raises(ProtocolError, match=culprit) as exc:
            result = real.decode(dims, data)
        assert result is None, what
        assert name in str(exc.value)
        n += 1
    assert n >= 5


def test_an_edited_msg_file_is_rejected(tmp_path):
    text = (MSG_DIR / "ControllerState.msg").read_text()
    edited = text.replace("float64 error_kappa", "float64 error_theta")
    assert edited != text
    (tmp_path / "ControllerState.msg").write_text(edited)
    other = C.Codec(C.load_definitions(tmp_path)["ControllerState"])
    dims, data = other.encode(example_values(other.definition))
    with pytest.raises(ProtocolError, match="error_theta.*error_kappa"):
        C.codec_for("ControllerState").decode(dims, data)
    # and the unedited copy agrees with the real one
    (tmp_path / "ControllerState.msg").write_text(text)
    same = C.Codec(C.load_definitions(tmp_path)["ControllerState"])
    values = example_values(same.definition)
    assert C.codec_for("ControllerState").decode(*same.encode(values)) == normalised(same.definition, values)


@pytest.mark.parametrize("sender", NAMES)
def test_wrong_message_type_is_rejected(sender):
    dims, data = C.codec_for(sender).encode(example_values(DEFS[sender]))
    for receiver in NAMES:
        if receiver != sender:
            with pytest.raises(ProtocolError, match=f"expected a origami_arm_vs/{receiver} message, "
                                                    f"got a origami_arm_vs/{sender} message"):
                C.codec_for(receiver).decode(dims, data)


# --- malformed messages ----------------------------------------------------------------------

@pytest.fixture
def good():
    codec = C.codec_for("ControllerState")
    values = example_values(codec.definition)
    values.update(status=1, updated=0, saturated=[0, 1], at_limit=[0, 1])
    dims, data = codec.encode(values)
    assert codec.decode(dims, data)["status"] == 1
    return codec, dims, data


def index_of(dims, field):
    """Index into data of the first element of ``field``."""
    offset = 0
    for label, size, _ in dims[1:]:
        if label == field:
            return offset
        offset += size
    raise KeyError(field)


def decode_fails(codec, dims, data, match, **kw):
    result = None
    dims_before, data_before = list(dims), list(data)
    with pytest.raises(ProtocolError, match=match):
        result = codec.decode(dims, data, **kw)
    assert result is None
    assert (list(dims), list(data)) == (dims_before, data_before)


def test_layout_errors(good):
    codec, dims, data = good
    decode_fails(codec, [], data, "empty layout")
    decode_fails(codec, dims[1:], data, "does not name an origami_arm_vs message")
    decode_fails(codec, [("origami_arm_vs/ControllerState", 1, 0)] + dims[1:], data, "size 0 and stride 0")
    e = [d[0] for d in dims].index("error_s")
    decode_fails(codec, dims[:e] + [("error_S", 1, 1)] + dims[e + 1:], data, "'error_S'.*'error_s'")
    decode_fails(codec, dims + [("spare", 1, 1)], data + [0.0], "extra fields.*spare")
    decode_fails(codec, dims[:-1], data[:-1], "layout ends before field 'status'")
    j = [d[0] for d in dims].index("jacobian")
    decode_fails(codec, dims[:j] + [("jacobian", 3, 3)] + dims[j + 1:], data[:-1], "jacobian: size 3.*4")
    decode_fails(codec, dims[:j] + [("jacobian", 4, 1)] + dims[j + 1:], data, "jacobian: stride 1")
    decode_fails(codec, dims[:2] + [("stamp", 1)] + dims[3:], data, "layout dim 2")
    decode_fails(codec, dims[:2] + [("stamp", -1, -1)] + dims[3:], data, "layout dim 2")
    decode_fails(codec, dims, data, "data_offset", data_offset=1)


def test_length_errors(good):
    codec, dims, data = good
    decode_fails(codec, dims, data[:-1], f"data has {len(data) - 1} values, the layout {len(data)}")
    decode_fails(codec, dims, data + [0.0], f"data has {len(data) + 1} values")
    decode_fails(codec, dims, [], "data has 0 values")
    decode_fails(codec, dims, ["a"] * len(data), "not a sequence of numbers")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_is_rejected_in_every_position(good, bad):
    codec, dims, data = good
    for i in range(len(data)):
        corrupt = list(data)
        corrupt[i] = bad
        decode_fails(codec, dims, corrupt, "must be finite")


@pytest.mark.parametrize("field, bad, why", [
    ("status", 1.5, "integral"), ("status", 256.0, "out of the range"), ("status", -1.0, "out of the range"),
    ("active", 0.999999, "integral"), ("saturated", 256.0, "out of the range"), ("updated", 1e300, "out of the range"),
])
def test_bad_integers_are_rejected(good, field, bad, why):
    codec, dims, data = good
    corrupt = list(data)
    corrupt[index_of(dims, field)] = bad
    decode_fails(codec, dims, corrupt, f"ControllerState.{field} .decode.*{why}")


def test_encode_validates(good):
    codec, dims, data = good
    values = codec.decode(dims, data)
    with pytest.raises(ProtocolError, match=r"missing fields \['status'\]"):
        codec.encode({k: v for k, v in values.items() if k != "status"})
    with pytest.raises(ProtocolError, match=r"unknown fields \['bogus'\]"):
        codec.encode({**values, "bogus": 1})
    cases = [("jacobian", [1.0, 2.0, 3.0], "expected 4 values"), ("jacobian", np.ones((2, 2)), "flat sequence"),
             ("jacobian", 1.0, "flat sequence"), ("error_s", [1.0], "expected one float64"),
             ("error_s", math.nan, "finite"), ("error_s", "1.0", "not a number"), ("error_s", None, "not a number"),
             ("saturated", [0, math.inf], "finite"), ("status", 2.5, "integral"), ("status", 300, "out of the range"),
             ("active", -1, "out of the range")]
    for field, bad, why in cases:
        with pytest.raises(ProtocolError, match=f"{field}.*{why}"):
            codec.encode({**values, field: bad})
    with pytest.raises(ProtocolError, match="mapping"):
        codec.encode(list(values.values()))


# --- parsing ---------------------------------------------------------------------------------

def test_parser_reads_the_supported_syntax(tmp_path):
    (tmp_path / "AllTypes.msg").write_text(
        "# AllTypes: a test message\n# second doc line\n\n"
        "int8 LOW = -128   # spaces around '='\n"
        "float64 GAIN=0.5\n"
        "bool ON=true\n"
        "uint8\tTABBED=7\n"
        "\n"
        "float64 a   # px\n"
        "float32 b\n"
        "bool c      # flag\n"
        "byte d\nchar e\nint8 f\nuint8 g\nint16 h\nuint16 i\nint32 j\nuint32 k\n"
        "uint8[3] fixed_three  # three of them\n"
        "int32[] var_len\n"
        "# a trailing comment line\n")
    mdef = C.load_definitions(tmp_path)["AllTypes"]
    assert mdef.doc == "AllTypes: a test message\nsecond doc line"
    assert mdef.constants == {"LOW": -128, "GAIN": 0.5, "ON": 1, "TABBED": 7}
    assert [f.name for f in mdef.fields] == list("abcdefghijk") + ["fixed_three", "var_len"]
    assert mdef.fields[0] == C.FieldDef("a", "float64", "scalar", None, "px")
    assert mdef.fields[-2] == C.FieldDef("fixed_three", "uint8", "fixed", 3, "three of them")
    assert mdef.fields[-1] == C.FieldDef("var_len", "int32", "variable", None, "")
    codec = C.Codec(mdef)
    values = example_values(mdef)
    values.update(f=-128, j=-2**31, k=2**32 - 1, b=np.float32(1e38).item())
    assert codec.decode(*codec.encode(values)) == normalised(mdef, values)
    with pytest.raises(ProtocolError, match="AllTypes.b .encode.*range of float32"):
        codec.encode({**values, "b": 1e39})
    with pytest.raises(ProtocolError, match="AllTypes.f .encode.*range of int8"):
        codec.encode({**values, "f": -129})


@pytest.mark.parametrize("line, why", [
    ("string label", "strings are not supported"),
    ("string<=8 label", "strings are not supported"),
    ("wstring label", "strings are not supported"),
    ("geometry_msgs/Point p", "nested or unknown type 'geometry_msgs/Point'"),
    ("Header header", "nested or unknown type 'Header'"),
    ("float64[<=5] x", "bounded arrays are not supported"),
    ("int64 n", "int64 cannot be carried exactly"),
    ("uint64[] n", "uint64 cannot be carried exactly"),
    ("float64 x 1.0", "default values are not supported"),
    ("float64[0] x", "bad array size"),
    ("float64[n] x", "bad array size"),
    ("float64", "expected 'type name'"),
    ("float64 BadName", "lower_snake_case"),
    ("float64 bad__name", "lower_snake_case"),
    ("float64 x\nfloat64 x", "duplicate name 'x'"),
    ("uint8 X=300", "out of the range of uint8"),
    ("uint8 X=1.5", "is not a uint8"),
    ("float64 X=nan", "out of the range"),
    ("bool X=maybe", "is not a bool"),
    ("uint8[2] X=1", "array constants"),
    ("uint8 lower=1", "UPPER_CASE"),
    ("uint8 X=", "cannot parse constant"),
    ("float64 x-y", "lower_snake_case"),
])
def test_unsupported_syntax_is_a_parse_error_with_file_and_line(tmp_path, line, why):
    (tmp_path / "Bad.msg").write_text("# Bad: a test message\nfloat64 stamp  # s\n" + line + "\n")
    bad_line = 3 + line.count("\n")
    with pytest.raises(ProtocolError, match=why) as exc:
        C.load_definitions(tmp_path)
    assert f"Bad.msg:{bad_line}:" in str(exc.value)


def test_bad_file_and_directory_names(tmp_path):
    (tmp_path / "lower_case.msg").write_text("float64 x\n")
    with pytest.raises(ProtocolError, match="CamelCase"):
        C.load_definitions(tmp_path)
    with pytest.raises(ConfigurationError, match="does not exist"):
        C.load_definitions(tmp_path / "nowhere")


def test_doc_only_files_are_skipped_anywhere(tmp_path):
    (tmp_path / "Doc.msg").write_text("# DOC-ONLY: a convention\nstring anything goes here\n")
    (tmp_path / "Real.msg").write_text("float64 x  # px\n")
    assert list(C.load_definitions(tmp_path)) == ["Real"]


# --- a real std_msgs/Float64MultiArray (needs rclpy; skipped in plain python3) -----------------

def test_through_a_real_float64multiarray():
    pytest.importorskip("rclpy")
    std_msgs = pytest.importorskip("std_msgs.msg")
    from rclpy.serialization import deserialize_message, serialize_message

    codec = C.codec_for("ModuleArcs")
    values = example_values(codec.definition, n=2)
    values.update(n_modules=2, active=1, frozen=[1, 0], kappa=[-3.1e-3, 1.25e-3])
    dims, data = codec.encode(values)
    msg = std_msgs.Float64MultiArray(data=data)
    msg.layout.dim = [std_msgs.MultiArrayDimension(label=l, size=n, stride=s) for l, n, s in dims]
    wire = deserialize_message(serialize_message(msg), std_msgs.Float64MultiArray)
    for m in (msg, wire):
        out = codec.decode(m.layout.dim, m.data, data_offset=m.layout.data_offset)
        assert out == normalised(codec.definition, values)
        assert out["kappa"] == (-3.1e-3, 1.25e-3) and out["frozen"] == (1, 0)
    with pytest.raises(ProtocolError, match="expected a origami_arm_vs/Features message"):
        C.codec_for("Features").decode(wire.layout.dim, wire.data)
