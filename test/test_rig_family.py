"""The randomized rig family (issue 12, item 4): reproducible, inside its ranges, goals the drawn rig
itself reaches with both markers in view, and the nominal rig is the demo's."""
import dataclasses
import json
import math
import pathlib
import re

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from origami_arm_vs.errors import ConfigurationError
from origami_arm_vs.model.arc import wrap_angle
from origami_arm_vs.sim.pinhole import CameraPose
from origami_arm_vs.sim.rig_family import RANGE_FIELDS, FamilyRanges, Rig, draw_rig, nominal_rig
from origami_arm_vs.parameters import from_parameters
from origami_arm_vs.sim.simulator import SIMULATOR_PARAMETERS, ArmSimulator, SimConfig

ROOT = pathlib.Path(__file__).resolve().parents[1]
FAMILY = FamilyRanges()
seeds = st.integers(min_value=0, max_value=2 ** 31 - 1)
indices = st.integers(min_value=0, max_value=10_000)


def _inside(x, r, tol=1e-12):
    return r[0] - tol <= x <= r[1] + tol


@pytest.mark.slow
@settings(max_examples=20)
@given(seeds, indices)
def test_a_seed_and_index_reproduce_the_same_rig(seed, index):
    a, b = draw_rig(FAMILY, seed, index), draw_rig(FAMILY, seed, index)
    assert a == b
    assert a.sim != draw_rig(FAMILY, seed, index + 1).sim


def test_rig_k_does_not_depend_on_how_many_are_drawn():
    many = [draw_rig(FAMILY, 3, k) for k in range(5)]
    assert draw_rig(FAMILY, 3, 4) == many[4]


@settings(max_examples=30)
@given(seeds, indices)
def test_every_draw_lies_within_its_ranges(seed, index):
    rig = draw_rig(FAMILY, seed, index)
    c, r = rig.sim, FAMILY
    assert all(_inside(x, r.offset_error) for x in c.offset_error) and len(c.offset_error) == 2
    assert all(_inside(x, r.actuator_gain_error) for x in c.actuator_gain_error)
    assert _inside(c.actuator_tau_s, r.actuator_tau_s) and _inside(c.dead_band_mm_s, r.dead_band_mm_s)
    cam = c.camera_pose
    assert _inside(cam.tilt_deg, r.tilt_deg) and _inside(cam.pan_deg, r.pan_deg) and _inside(cam.roll_deg, r.roll_deg)
    assert c.intrinsics.fx == c.intrinsics.fy and _inside(c.intrinsics.fx, r.focal_px)
    assert _inside(cam.distance_mm, r.distance_mm) and _inside(c.camera_rate_hz, r.camera_rate_hz)
    assert _inside(c.latency_s[0], r.latency_s) and _inside(c.latency_s[1], r.latency_s)
    assert c.latency_s[0] <= c.latency_s[1]
    assert _inside(c.marker_side_mm, r.marker_side_mm) and _inside(c.pixel_noise_px, r.pixel_noise_px)
    for mount, along in ((c.base_mount, 0.0), (c.ee_mount, -20.0)):
        assert mount.offset_mm[0] == along and mount.angle_rad == 0.0
        assert _inside(mount.offset_mm[1], r.mount_across_mm)
    # The camera looks at a point given relative to the base (heading +y): along = y, across = -x.
    assert _inside(cam.target_mm[1], r.target_along_mm, 1e-9) and _inside(-cam.target_mm[0], r.target_across_mm, 1e-9)
    g = c.geometry
    L = np.asarray(rig.goal_lengths_mm)
    assert L.shape == (2, 2)
    assert (np.all(L >= g.length_min_mm + r.goal_inner_margin_mm)
            and np.all(L <= g.length_max_mm - r.goal_inner_margin_mm))


@settings(max_examples=15)
@given(seeds, indices)
def test_the_goal_is_where_the_simulator_puts_the_true_tip_and_both_markers_are_seen(seed, index):
    """Ground truth of "reachable" is the drawn rig: the simulator started at the goal's tendon
    lengths images its true tip on the goal, and its own camera detects both markers there and
    in the shrunk state."""
    rig = draw_rig(FAMILY, seed, index)
    at_goal = ArmSimulator(dataclasses.replace(rig.sim, initial_lengths_mm=rig.goal_lengths_mm, drop_probability=0.0))
    gt = at_goal.ground_truth()
    tip = gt.arcs_mm[-1].tip()
    p = at_goal.project(np.array([tip.position, tip.position + 1e-3 * tip.tangent]))
    assert np.hypot(*(p[0] - rig.goal.position)) < 1e-6
    assert abs(wrap_angle(math.atan2(*(p[1] - p[0])[::-1]) - rig.goal.psi)) < 1e-5
    for sim in (at_goal, ArmSimulator(dataclasses.replace(rig.sim, drop_probability=0.0))):
        sim.step(np.zeros(4), 0.5)
        frames = sim.poll_frames()
        assert frames and all(f.base is not None and f.ee is not None for f in frames)


def test_a_zoomed_camera_still_gets_goals_in_view_not_a_blind_rig():
    tight = dataclasses.replace(FAMILY, focal_px=(1100.0, 1100.0), distance_mm=(450.0, 450.0))
    for k in range(5):
        rig = draw_rig(tight, 0, k)
        assert rig.sim.intrinsics.fx == 1100.0 and rig.sim.camera_pose.distance_mm == 450.0
        sim = ArmSimulator(dataclasses.replace(rig.sim, initial_lengths_mm=rig.goal_lengths_mm))
        sim.step(np.zeros(4), 0.5)
        assert all(f.ee is not None for f in sim.poll_frames())


def test_a_family_that_cannot_frame_the_arm_is_refused_with_a_reason():
    blind = dataclasses.replace(FAMILY, target_along_mm=(5000.0, 5000.0), rig_attempts=2, goal_attempts=3)
    with pytest.raises(ConfigurationError, match="inside the image"):
        draw_rig(blind, 0, 0)


def test_zero_width_ranges_pin_the_drawn_values():
    pinned = dataclasses.replace(FAMILY, tilt_deg=(7.0, 7.0), roll_deg=(90.0, 90.0), offset_error=(0.1, 0.1),
                                 mount_across_mm=(4.0, 4.0), mount_centred_fraction=0.0)
    rig = draw_rig(pinned, 1, 2)
    assert rig.sim.camera_pose.tilt_deg == 7.0 and rig.sim.camera_pose.roll_deg == 90.0
    assert rig.sim.offset_error == (0.1, 0.1)
    assert rig.sim.base_mount.offset_mm == (0.0, 4.0) and rig.sim.ee_mount.offset_mm == (-20.0, 4.0)


def test_mounts_are_drawn_both_centred_and_off_the_backbone():
    across = [m.offset_mm[1] for k in range(40) for m in (draw_rig(FAMILY, 5, k).sim.base_mount,)]
    assert any(a == 0.0 for a in across) and any(abs(a) > 5.0 for a in across)


def test_default_ranges_are_at_least_as_wide_as_issue_12s_table():
    table = {"offset_error": (-0.2, 0.2), "actuator_gain_error": (-0.25, 0.25), "actuator_tau_s": (0.05, 0.2),
             "dead_band_mm_s": (0.0, 0.3), "tilt_deg": (-20.0, 20.0), "pan_deg": (-20.0, 20.0),
             "roll_deg": (-180.0, 180.0), "focal_px": (600.0, 1100.0), "distance_mm": (450.0, 850.0),
             "camera_rate_hz": (10.0, 30.0), "latency_s": (0.05, 0.15), "marker_side_mm": (20.0, 40.0),
             "pixel_noise_px": (0.0, 0.5)}
    for name, (lo, hi) in table.items():
        r = getattr(FAMILY, name)
        assert r[0] <= lo + 1e-12 and r[1] >= hi - 1e-12, name
    assert FAMILY.mount_across_mm[0] < 0.0 < FAMILY.mount_across_mm[1] and 0.0 < FAMILY.mount_centred_fraction < 1.0


def test_ranges_round_trip_through_json():
    text = json.dumps(FAMILY.to_json())
    data = json.loads(text)
    assert set(RANGE_FIELDS) <= set(data) and data["focal_px"] == [600.0, 1100.0]
    assert FamilyRanges.from_json(data) == FAMILY
    with pytest.raises(ConfigurationError, match="unknown"):
        FamilyRanges.from_json({**data, "tilt": [0, 1]})


@pytest.mark.parametrize("bad", [{"tilt_deg": (5.0, -5.0)}, {"pan_deg": (-90.0, 0.0)}, {"focal_px": (0.0, 10.0)},
                                 {"latency_s": (-0.1, 0.1)}, {"offset_error": (-1.0, 0.0)},
                                 {"mount_centred_fraction": 1.5}, {"marker_side_mm": (float("nan"), 1.0)}])
def test_bad_ranges_are_refused(bad):
    with pytest.raises(ConfigurationError):
        FamilyRanges(**bad)


def test_the_nominal_rig_is_the_demos_rig():
    """Today's demo: ``make demo`` starts arm_simulator with config/params.yaml and GOAL."""
    # The node's own construction: the parameter table's defaults, params.yaml laid over them.
    params = yaml.safe_load((ROOT / "config" / "params.yaml").read_text())
    prm = {q.name: q.default for q in SIMULATOR_PARAMETERS}
    prm.update(params["/**"]["ros__parameters"])
    prm.update(params["arm_simulator"]["ros__parameters"])
    demo = from_parameters(SimConfig, prm, n_modules=prm["n_modules"], camera_pose=from_parameters(CameraPose, prm),
                           latency_s=(prm["latency_min_s"], prm["latency_max_s"]))
    rig = nominal_rig()
    assert isinstance(rig, Rig) and rig.name == "nominal"
    assert rig.sim == demo
    goal = re.search(r"^GOAL_2 := ([\d.]+),([\d.]+),([\d.]+)", (ROOT / "Makefile").read_text(), re.M)  # 2 modules
    u, v, deg = (float(x) for x in goal.groups())
    assert (rig.goal.u, rig.goal.v) == (u, v) and rig.goal.psi == pytest.approx(math.radians(deg))
