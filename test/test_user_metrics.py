"""User-facing metrics (issue 12, item 1): the true tip against the goal, the grown body against the
curve it can follow, contacts, bending overshoot — hand-computable cases and the simulator's truth."""
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from origami_arm_vs.evaluation.user_metrics import (UserMetricConfig, bending_overshoot, body_deviation_px,
                                                     summarize_user, tip_error, user_metrics)
from origami_arm_vs.model.arc import Arc, Pose, chain
from origami_arm_vs.model.sweep import followable_arc
from origami_arm_vs.sim.loop import LoopConfig, RunRecord, run_closed_loop
from origami_arm_vs.sim.pinhole import CameraPose
from origami_arm_vs.sim.rig_family import FamilyRanges, draw_rig
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig

# The default camera is untilted: the image is the plane scaled by f / distance, the base (world
# origin, heading +y) images at (640, 360 - 230 K) heading +v, and (0, 230) mm at the principal point.
K = 920.0 / 650.0
BASE_PX = Pose(640.0, 360.0 - 230.0 * K, math.pi / 2)


def test_tip_error_is_distance_and_wrapped_heading():
    assert tip_error(Pose(100.0, 100.0, 0.0), Pose(103.0, 104.0, math.radians(2.0))) == pytest.approx((5.0, 2.0))
    err = tip_error(Pose(0.0, 0.0, math.pi - 0.01), Pose(0.0, 0.0, -math.pi + 0.01))[1]
    assert err == pytest.approx(math.degrees(0.02))


def test_a_straight_body_is_off_a_curve_it_could_follow_but_not_off_one_it_cannot():
    desired = (Arc(Pose(0.0, 0.0, 0.0), 100.0, 0.01),)
    straight = np.column_stack([np.linspace(0.0, 100.0, 201), np.zeros(201)])
    # Radius 100 about (0, 100): the end (100, 0) is hypot(100, 100) - 100 from the circle.
    assert body_deviation_px(straight, desired, 0, 100.0, (-2.0, 2.0)) == pytest.approx(math.sqrt(2) * 100 - 100,
                                                                                        abs=1e-6)
    assert body_deviation_px(straight, desired, 0, 100.0, (0.0, 0.0)) == pytest.approx(0.0, abs=1e-9)
    on_curve = desired[0].points(50)
    assert body_deviation_px(on_curve, desired, 0, 100.0, (-2.0, 2.0)) == pytest.approx(0.0, abs=1e-6)


@settings(max_examples=100)
@given(st.floats(-3.0, 3.0), st.floats(10.0, 400.0), st.floats(0.0, 1.0), st.floats(-3.0, 0.0), st.floats(0.0, 3.0),
       st.floats(-math.pi, math.pi))
def test_a_body_on_its_followable_curve_deviates_by_nothing(theta_star, s_star, frac, lo, hi, psi):
    desired = (Arc(Pose(100.0, 50.0, psi), s_star, theta_star / s_star),)
    body = followable_arc(desired[0], frac * s_star, (lo, hi)).points(40)
    assert body_deviation_px(body, desired, 0, frac * s_star, (lo, hi)) < 1e-6 * s_star + 1e-9


@settings(max_examples=100)
@given(st.floats(0.1, 3.0), st.sampled_from([-1.0, 1.0]), st.floats(0.0, 0.5), st.floats(0.0, 1.0))
def test_bending_overshoot_is_the_peak_excess_over_theta_star(mag, sign, over, before):
    theta_star = sign * mag
    history = theta_star * np.array([0.0, before, 1.0 + over, 1.0])
    pct, excess = bending_overshoot(history, theta_star, 0.1)
    assert pct == pytest.approx(100.0 * over, abs=1e-9) and excess == pytest.approx(mag * over, abs=1e-12)


def test_bending_overshoot_is_a_share_of_theta_star():
    assert bending_overshoot(np.array([0.0, 0.5, 1.1, 1.0]), 1.0, 0.1) == pytest.approx((10.0, 0.1))
    assert bending_overshoot(np.array([0.0, -1.2, -1.0]), -1.0, 0.1) == pytest.approx((20.0, 0.2))
    assert bending_overshoot(np.array([0.0, 0.9]), 1.0, 0.1) == (0.0, 0.0)
    pct, excess = bending_overshoot(np.array([0.0, 0.08]), 0.05, 0.1)
    assert pct is None and excess == pytest.approx(0.03)


def _record(lengths_per_cycle, active, targets, desired, goal, done=True, clearance=None):
    n = len(active)
    t = 0.1 * np.arange(n)
    return RunRecord(goal=goal, base=BASE_PX, targets=np.asarray(targets, dtype=float), desired=tuple(desired),
                     px_per_mm=K, t=t, active=np.asarray(active), tendon_mm=np.asarray(lengths_per_cycle, dtype=float),
                     clearance_px=None if clearance is None else np.asarray(clearance, dtype=float),
                     clearance_grown_px=None if clearance is None else np.asarray(clearance, dtype=float),
                     switch_times=[0.0, 0.1], done_time=float(t[-1]) if done else None,
                     failure=None if done else "did not converge")


def test_tip_error_of_a_run_is_the_true_tip_imaged_against_the_goal():
    # Both modules straight, 150 + 80 mm: the true tip is (0, 230) mm -> the principal point, heading 90°.
    L = [[[150.0, 150.0], [80.0, 80.0]]] * 3
    desired = chain(BASE_PX, [(150.0 * K, 0.0), (80.0 * K, 0.0)])
    goal = Pose(643.0, 364.0, math.radians(92.0))
    rec = _record(L, [0, 1, 1], [(150.0 * K, 0.0), (80.0 * K, 0.0)], desired, goal)
    m = user_metrics(rec, SimConfig())
    assert m["ee_err_px"] == pytest.approx(5.0, abs=1e-9) and m["heading_err_deg"] == pytest.approx(2.0, abs=1e-9)
    assert m["body_dev_px"] == pytest.approx(0.0, abs=1e-6)
    assert m["converged"] is False                          # 5 px > 3 px: features do not matter
    assert user_metrics(rec, SimConfig(), UserMetricConfig(tip_tol_px=6.0, heading_tol_deg=3.0))["converged"] is True
    not_done = _record(L, [0, 1, 1], [(150.0 * K, 0.0), (80.0 * K, 0.0)], desired, BASE_PX, done=False)
    assert user_metrics(not_done, SimConfig(),
                        UserMetricConfig(tip_tol_px=1e9, heading_tol_deg=1e9))["converged"] is False


def test_body_deviation_and_bending_overshoot_of_a_run():
    # Module 1 straight at 100 mm, the desired module 1 is 100 mm bent by 0.5 rad: at s = 100 mm the
    # true tendons allow θ in [-1, 0.5], so it could follow the curve and is off it by
    # K (hypot(100, 200) - 200) at its tip. Module 2 is shrunk and carried: not counted.
    desired = chain(BASE_PX, [(100.0 * K, 0.5 / (100.0 * K)), (80.0 * K, 0.0)])
    rec = _record([[[100.0, 100.0], [80.0, 80.0]]] * 2, [0, 0], [(100.0 * K, 0.5 / (100.0 * K)), (80.0 * K, 0.0)],
                  desired, BASE_PX)
    rec.switch_times = [0.0]
    m = user_metrics(rec, SimConfig())
    assert m["body_dev_px"] == pytest.approx(K * (math.hypot(100.0, 200.0) - 200.0), rel=1e-3)
    assert m["modules"][0]["bend_overshoot_pct"] == 0.0 and m["modules"][1]["activated"] is False
    # Bent beyond θ*: l1 = 120, l23 = 160 mm with d = 40 gives θ = 2/3 rad, s = 440/3 mm; θ* = 0.6 rad.
    s = 440.0 / 3.0
    desired = chain(BASE_PX, [(s * K, 0.6 / (s * K)), (80.0 * K, 0.0)])
    rec = _record([[[80.0, 80.0], [80.0, 80.0]], [[120.0, 160.0], [80.0, 80.0]]], [0, 0],
                  [(s * K, 0.6 / (s * K)), (80.0 * K, 0.0)], desired, BASE_PX)
    rec.switch_times = [0.0]
    m = user_metrics(rec, SimConfig())
    assert m["bend_overshoot_pct"] == pytest.approx(100.0 * (2.0 / 3.0 - 0.6) / 0.6, rel=1e-6)
    assert m["modules"][0]["bend_excess_rad"] == pytest.approx(2.0 / 3.0 - 0.6, rel=1e-6)


def test_contacts_count_episodes_of_the_whole_body():
    L = [[[80.0, 80.0], [80.0, 80.0]]] * 5
    desired = chain(BASE_PX, [(80.0 * K, 0.0), (80.0 * K, 0.0)])
    rec = _record(L, [0] * 5, [(80.0 * K, 0.0), (80.0 * K, 0.0)], desired, BASE_PX,
                  clearance=[10.0, 3.0, 2.0, 8.0, 4.0])
    assert user_metrics(rec, SimConfig())["contacts"] == 2
    rec.clearance_px = np.array([10.0, 9.0, 6.0, 8.0, 7.0])
    assert user_metrics(rec, SimConfig())["contacts"] == 0


def test_an_ik_refused_run_is_counted_and_not_converged():
    rec = RunRecord(goal=BASE_PX, base=BASE_PX, targets=np.zeros((2, 2)), desired=(), px_per_mm=K,
                    failure="unreachable goal (heading): no shape reaches it")
    m = user_metrics(rec, SimConfig())
    assert m["ik_refused"] and not m["converged"] and m["ee_err_px"] is None
    s = summarize_user([m, {**m, "ik_refused": False, "converged": True, "ee_err_px": 2.0}])
    assert (s["goals"], s["converged"], s["ik_refused"]) == (2, 1, 1)
    assert s["ee_err_px"] == {"median": 2.0, "worst": 2.0, "undefined": 1}


def test_the_reconstructed_truth_is_the_simulators_under_a_tilted_rolled_camera_and_model_errors():
    cfg = SimConfig(camera_pose=CameraPose(tilt_deg=17.0, pan_deg=-9.0, roll_deg=40.0), offset_error=(0.2, -0.15),
                    initial_lengths_mm=((150.0, 120.0), (110.0, 95.0)))
    gt = ArmSimulator(cfg).ground_truth()
    tip = gt.module_tips_px[-1]
    L = [np.asarray(cfg.initial_lengths_mm)] * 2
    desired = chain(BASE_PX, [(100.0, 0.0), (100.0, 0.0)])
    m = user_metrics(_record(L, [1, 1], [(100.0, 0.0), (100.0, 0.0)], desired,
                             Pose(tip[0] + 3.0, tip[1] - 4.0, 0.0)), cfg)
    assert m["ee_err_px"] == pytest.approx(5.0, abs=1e-9)


@pytest.mark.slow
def test_a_closed_loop_run_on_a_drawn_rig_agrees_with_the_loops_own_ground_truth():
    rig = draw_rig(FamilyRanges(), 0, 2)
    rec = run_closed_loop(ArmSimulator(rig.sim), rig.goal, LoopConfig())
    assert rec.failure is None and rec.done_time is not None
    m = user_metrics(rec, rig.sim)
    final_tip = np.asarray(rec.snapshots[-1][1][-1][-1])
    assert m["ee_err_px"] == pytest.approx(float(np.hypot(*(final_tip - rig.goal.position))), abs=1e-6)
    assert all(mm["activated"] for mm in m["modules"]) and m["body_dev_px"] > 0.0
    assert m["converged"] == (m["ee_err_px"] <= 3.0 and m["heading_err_deg"] <= 1.0)
    # The same run judged against a goal moved by 10 px is not converged, whatever its features did.
    moved = dataclasses.replace(rec, goal=Pose(rig.goal.u + 10.0, rig.goal.v, rig.goal.psi))
    assert user_metrics(moved, rig.sim)["converged"] is False


def test_the_family_bench_reports_a_rig_that_breaks_instead_of_dropping_it():
    from origami_arm_vs.evaluation.family_bench import run_family, table

    blind = dataclasses.replace(FamilyRanges(), target_along_mm=(5000.0, 5000.0), rig_attempts=1, goal_attempts=2)
    out = run_family(1, 0, 1.0, workers=1, ranges=blind, progress=lambda line: None)
    (r,) = out["rigs"]
    assert "ConfigurationError" in r["error"] and r["converged"] is False
    assert out["summary"]["broken"] == 1 and out["summary"]["converged"] == 0
    assert out["family"]["target_along_mm"] == [5000.0, 5000.0]
    text = table(out["summary"], 1.0)
    assert "ee_err_px med/worst" in text and "x1" in text


def test_the_family_bench_runs_rigs_of_three_modules_judged_on_their_true_tip():
    from origami_arm_vs.evaluation.family_bench import run_family

    out = run_family(1, 0, 1.0, workers=1, progress=lambda line: None, n_modules=3)
    (r,) = out["rigs"]
    assert out["n_modules"] == 3 and "error" not in r, r.get("traceback")
    assert len(r["rig"]["offset_error"]) == 3 and len(r["rig"]["goal_lengths_mm"]) == 3, r["rig"]
    assert r["converged"] is True and math.isfinite(r["ee_err_px"]) and r["ee_err_px"] >= 0.0, r
