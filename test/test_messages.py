"""The package messages' checks (origami_arm_vs.messages) on real generated classes and on records.

Every received ``origami_arm_vs_msgs`` message passes :func:`messages.check` before a node uses it:
NaN and infinity anywhere, an array whose length disagrees with its ``n_*`` count, an enum value
none of the message's constants, an out-of-range stamp are refused whole. The node helpers
:func:`nodes.common.encode` / :func:`decode` turn plain values into typed messages and back; the
same checks run on the dataclasses ``rosbags`` decodes from a record, so a record's fields are the
fields a node sees.
"""
from __future__ import annotations

import math

import pytest

import origami_arm_vs_msgs.msg as M  # built by make venv: a missing build is a failure, not a skip

from origami_arm_vs.errors import ProtocolError  # noqa: E402
from origami_arm_vs.messages import as_dict, check, constants, problem  # noqa: E402
from origami_arm_vs.nodes.common import decode, encode  # noqa: E402

VALID = {
    "Features": {"stamp": 12.5, "frame_id": "cam", "active": 1, "s": 180.2, "kappa": 0.0031, "frames": 3,
                 "ee_valid": True, "ee_u": 700.0, "ee_v": 420.0, "ee_psi": 1.9},
    "Reference": {"stamp": 3.0, "active": 0, "s_ref": 100.0, "kappa_ref": -0.002, "s_dot_ref": 20.0,
                  "kappa_dot_ref": 0.0, "phase": 1, "n_modules": 2},
    "ModuleArcs": {"stamp": 1.0, "n_modules": 2, "active": 1, "base_u": (1.0, 2.0), "base_v": (3.0, 4.0),
                   "base_psi": (0.1, 0.2), "s": (50.0, 60.0), "kappa": (0.001, -0.001), "frozen": (True, False)},
    "ControllerState": {"stamp": 5.0, "measurement_stamp": 4.9, "active": 0, "error_s": 1.5, "error_kappa": 1e-4,
                        "jacobian": (1.0, 2.0, 3.0, 4.0), "saturated": (False, True), "at_limit": (False, False),
                        "updated": True, "status": 0, "tip_valid": True, "tip_error_px": 2.5, "tip_error_deg": 0.4},
    "GoalStatus": {"stamp": 2.0, "accepted": False, "reason": 1, "goal_u": 700.0, "goal_v": 400.0, "goal_psi": 1.9},
    "Obstacles": {"stamp": 2.0, "n_obstacles": 1, "u_min": (1.0,), "v_min": (2.0,), "u_max": (3.0,), "v_max": (4.0,)},
    "TipOffsetStatus": {"stamp": 7.0, "frame_id": "cam", "click_stamp": 6.5, "click_u": 640.0, "click_v": 147.7,
                        "accepted": True, "reason": 0, "module": 0, "offset_x_mm": -99.9, "offset_y_mm": -0.4,
                        "saved": True},
}


@pytest.mark.parametrize("name", sorted(VALID))
def test_encode_decode_round_trip(name):
    values = VALID[name]
    msg = encode(name, values)
    assert type(msg) is getattr(M, name)
    got = decode(name, msg)
    want = {"frame_id": "", **values}
    assert got.keys() == want.keys()
    for k, v in want.items():
        assert got[k] == pytest.approx(v, abs=1e-9) if isinstance(v, float) else got[k] == v, k


def test_header_and_time_fields_carry_stamps():
    msg = encode("ControllerState", VALID["ControllerState"])
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 0)
    assert (msg.measurement_stamp.sec, msg.measurement_stamp.nanosec) == (4, 900_000_000)
    msg = encode("TipOffsetStatus", VALID["TipOffsetStatus"])
    assert (msg.click_stamp.sec, msg.click_stamp.nanosec) == (6, 500_000_000)
    assert encode("Features", VALID["Features"]).header.frame_id == "cam"


def test_constants_come_from_the_definition():
    c = constants(M.Reference)
    assert c["PHASE_HOLDING"] == 4 and all(k.startswith("PHASE_") for k in c)
    assert constants(M.GoalStatus()) ["REASON_NOT_CALIBRATED"] == 6
    assert constants(M.TipOffsetStatus) == {"REASON_NONE": 0, "REASON_NO_EE_MARKER": 1, "REASON_ALREADY_GROWN": 2,
                                            "REASON_INVALID_CLICK": 3}


def _bad(name: str, **change):
    msg = encode(name, VALID[name])
    for k, v in change.items():
        setattr(msg, k, v)
    return msg


@pytest.mark.parametrize("name, change, words", [
    ("Features", {"s": math.nan}, "Features.s must be finite"),
    ("Features", {"kappa": math.inf}, "Features.kappa must be finite"),
    ("ModuleArcs", {"kappa": [0.0, -math.inf]}, "ModuleArcs.kappa must be finite"),
    ("ModuleArcs", {"s": [1.0]}, "n_modules = 2 but s has 1"),
    ("Obstacles", {"n_obstacles": 2}, "n_obstacles = 2 but u_min has 1"),
    ("Reference", {"phase": 9}, "Reference.phase = 9 is none of PHASE_IDLE=0"),
    ("ControllerState", {"status": 10}, "ControllerState.status = 10 is none of"),
    ("GoalStatus", {"reason": 8}, "GoalStatus.reason = 8 is none of"),
    ("ControllerState", {"jacobian": [1.0, math.nan, 0.0, 0.0]}, "jacobian must be finite"),
    ("TipOffsetStatus", {"reason": 4}, "TipOffsetStatus.reason = 4 is none of"),
    ("TipOffsetStatus", {"offset_x_mm": math.nan}, "TipOffsetStatus.offset_x_mm must be finite"),
    ("ModuleArcs", {"n_modules": 255, "base_u": [0.0] * 255}, "n_modules = 255 but base_v has 2"),
])
def test_a_bad_message_is_refused_whole(name, change, words):
    msg = _bad(name, **change)
    assert words in (problem(msg) or "")
    with pytest.raises(ProtocolError, match="must be finite|but|none of"):
        decode(name, msg)


def test_sane_lengths_and_stamps():
    msg = _bad("ModuleArcs", n_modules=0, base_u=[0.0] * 300)
    assert "more than 255" in problem(msg)
    msg = encode("Features", VALID["Features"])
    msg.header.frame_id = "x" * 300
    assert "frame_id is longer" in problem(msg)


def test_encode_refuses_what_decode_would():
    with pytest.raises(ProtocolError, match="finite"):
        encode("Features", {**VALID["Features"], "s": math.nan})
    with pytest.raises(ProtocolError, match="none of"):
        encode("Reference", {**VALID["Reference"], "phase": 7})
    with pytest.raises(ProtocolError, match="missing fields \\['kappa'\\]"):
        encode("Features", {k: v for k, v in VALID["Features"].items() if k != "kappa"})
    with pytest.raises(ProtocolError, match="unknown fields \\['sigma'\\]"):
        encode("Features", {**VALID["Features"], "sigma": 1.0})
    with pytest.raises(ProtocolError, match="integral"):
        encode("Features", {**VALID["Features"], "frames": 2.5})
    with pytest.raises(ProtocolError, match="ControllerState"):       # a fixed float64[4] gets 3
        encode("ControllerState", {**VALID["ControllerState"], "jacobian": (1.0, 2.0, 3.0)})
    with pytest.raises(ProtocolError, match="Features"):              # uint8 out of range
        encode("Features", {**VALID["Features"], "active": 300})


def test_decode_refuses_another_type():
    with pytest.raises(ProtocolError, match="expected a Features message, got Reference"):
        decode("Features", encode("Reference", VALID["Reference"]))


def test_a_recorded_message_reads_as_the_node_reads_it():
    """rclpy's CDR bytes, decoded by rosbags from the installed .msg text (as record.py does),
    give the same fields, and the checks work on rosbags' dataclasses too."""
    from rclpy.serialization import serialize_message
    from rosbags.typesys import Stores, get_typestore

    from origami_arm_vs.runtime.record import _register_package_types, package_message

    store = get_typestore(Stores.ROS2_JAZZY)
    _register_package_types(store)
    for name, values in VALID.items():
        msg = encode(name, values)
        typename = f"origami_arm_vs_msgs/msg/{name}"
        rec = store.deserialize_cdr(serialize_message(msg), typename)
        assert package_message(typename, rec) == (name, as_dict(msg))
    rec = store.deserialize_cdr(serialize_message(_bad("Features", s=math.nan)), "origami_arm_vs_msgs/msg/Features")
    assert "must be finite" in problem(rec)
    assert package_message("origami_arm_vs_msgs/msg/Features", rec) is None
    check(store.deserialize_cdr(serialize_message(encode("Features", VALID["Features"])),
                                "origami_arm_vs_msgs/msg/Features"))


def test_the_ros_free_copies_of_message_constants_match_the_definitions():
    from origami_arm_vs_msgs.msg import ControllerState, Reference

    from origami_arm_vs.runtime import converge

    assert converge.STATUS_ALIGNING == ControllerState.STATUS_ALIGNING
    assert converge.PHASE_HOLDING == Reference.PHASE_HOLDING
