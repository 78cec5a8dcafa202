"""Closed loop in one process: the core issue's acceptance run and the module switch.

The acceptance numbers are those of config/scenario_acceptance.yaml (20 random reachable goals,
tilt 15°, σ = 0.5 px, 100 ms latency, 0.2 mm/s dead band, J0 50 % off, tendon offsets 20 % off).
The 20 runs take ~160 s on one core of the CI machine; they are computed once per module, spread
over a pool of processes (each run is independent and seeded by its index, so the results are the
same in any process and any order).
"""
import multiprocessing
import os
import pathlib

import numpy as np
import pytest

from origami_arm_vs.model.arc import Pose
from origami_arm_vs.sim.loop import LoopConfig, run_closed_loop
from origami_arm_vs.evaluation.metrics import compute_metrics, summarize
from origami_arm_vs.evaluation.user_metrics import judge, summarize_user
from origami_arm_vs.evaluation.scenario import goal_from_shape, load_scenario
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig

pytestmark = pytest.mark.slow

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"


#: Processes for the independent closed-loop runs: the CI machine has 2 cores, and a run is
#: single-threaded (numpy on small arrays), so two halve the wall time; more would only queue.
WORKERS = max(1, min(2, os.cpu_count() or 1))


def _in_pool(fn, jobs: list) -> list:
    """``[fn(job) for job in jobs]``, in order, on WORKERS spawned processes (spawn, not fork: the
    pytest process may hold rclpy/DDS threads from other test modules)."""
    if WORKERS == 1 or len(jobs) == 1:
        return [fn(job) for job in jobs]
    with multiprocessing.get_context("spawn").Pool(min(WORKERS, len(jobs))) as pool:
        return pool.map(fn, jobs, chunksize=1)


def _acceptance_run(job):
    """Goal ``k`` of the acceptance scenario on its own seeded simulator: the record and its judgement."""
    from dataclasses import replace

    sim_config, loop_config, goal, k = job
    sim = ArmSimulator(replace(sim_config, seed=sim_config.seed + 1000 * k))
    rec = run_closed_loop(sim, goal, loop_config)
    return rec, judge(rec, sim.config)


@pytest.fixture(scope="module")
def acceptance():
    sc = load_scenario(CONFIG / "scenario_acceptance.yaml")
    assert len(sc.goals) == 20
    runs = _in_pool(_acceptance_run, [(sc.sim, sc.loop, goal, k) for k, goal in enumerate(sc.goals)])
    summary = summarize([m for _, m in runs])
    print("\nacceptance summary:", summary)
    print("user summary:", summarize_user([m["user"] for _, m in runs]))
    return runs, summary


def test_every_goal_converges(acceptance):
    runs, summary = acceptance
    failures = [(k, m["failure"]) for k, (_, m) in enumerate(runs) if not m["converged"]]
    assert not failures
    assert summary["converged"] == 20


def test_steady_state_errors_within_bounds(acceptance):
    runs, _ = acceptance
    for k, (_, m) in enumerate(runs):
        for mm in m["modules"]:
            assert abs(mm["steady_state_error_s_pct"]) < 1.0, (k, mm)
            assert mm["steady_state_error_theta_rad"] < 0.02, (k, mm)


def test_arc_length_overshoot_below_paper_baseline(acceptance):
    runs, _ = acceptance
    for k, (_, m) in enumerate(runs):
        for mm in m["modules"]:
            assert mm["overshoot_s_pct"] is not None and mm["overshoot_s_pct"] < 7.0, (k, mm)


@pytest.mark.xfail(strict=True, reason=(
    "a known trade, issue 12: since 26380c8 a module bends onto the curve as soon as it can (body deviation "
    "on the 50-rig family 11.9 -> 2.0 px median), and the curvature overshoot of the kappa *step* rose: on "
    "these 20 goals worst 15.6 % (7 of 38 modules above 7 %; with the old length-scaled kappa gain 15.1 %); "
    "as % of theta* worst 8.8 %. The user judges the body in px (user_metrics), which this test's paper "
    "measure does not see; doc/metrics.md, 'Curvature gain while short'"))
def test_curvature_overshoot_below_paper_baseline(acceptance):
    runs, _ = acceptance
    judged = [mm["overshoot_kappa_pct"] for _, m in runs for mm in m["modules"]
              if mm["overshoot_kappa_pct"] is not None]
    # Most modules bend far more than the noise: a test that judged none would prove nothing.
    assert len(judged) >= 30, len(judged)
    assert max(judged) < 7.0, max(judged)


def test_whole_body_deviation_while_growing(acceptance):
    runs, summary = acceptance
    for k, (_, m) in enumerate(runs):
        assert m["deviation_max_pct"] is not None and m["deviation_max_pct"] < 5.0, (k, m)
    assert summary["deviation_max_pct"]["worst"] < 5.0


def test_jacobian_resets_exactly_at_the_switch():
    sim = ArmSimulator(SimConfig(latency_s=(0.1, 0.1), pixel_noise_px=0.3, seed=4))
    goal = goal_from_shape(sim, [(150.0, 0.5), (150.0, -0.4)])
    rec = run_closed_loop(sim, goal, LoopConfig(jacobian_gain_error=0.5))
    assert rec.done_time is not None and len(rec.switch_times) == 2
    k = int(np.argmax(rec.active == 1))
    assert rec.t[k] == pytest.approx(rec.switch_times[1])
    # The first cycle of module 2 runs on exactly its J0; the last cycle of module 1 had adapted.
    # (J is kept in scaled units; the round trip may cost the last bit, hence rtol 1e-12.)
    assert np.allclose(rec.jacobian[k], rec.initial_jacobians[1], rtol=1e-12, atol=0) and not rec.updated[k]
    assert not np.allclose(rec.jacobian[k - 1], rec.initial_jacobians[0])
    # Module 1's channels are held while module 2 grows; after growth the tip alignment moves them all.
    growing_2 = (rec.active == 1) & (rec.t < rec.growth_time)
    assert growing_2.sum() > 20 and np.all(rec.v[growing_2][:, :2] == 0.0)
    assert rec.tip_align_start == pytest.approx(rec.growth_time) and np.any(rec.v[rec.t > rec.growth_time][:, :2] != 0)


def test_every_tip_lands_on_its_goal(acceptance):
    # What the user judges: the true end effector against the clicked goal (issue 12's floor:
    # 2 px median, 3 px worst, 1 deg worst), not the features.
    runs, _ = acceptance
    ee = np.array([m["user"]["ee_err_px"] for _, m in runs])
    head = np.array([m["user"]["heading_err_deg"] for _, m in runs])
    print(f"\ntip error median {np.median(ee):.2f} worst {ee.max():.2f} px; heading median "
          f"{np.median(head):.2f} worst {head.max():.2f} deg")
    assert np.median(ee) <= 2.0 and ee.max() <= 3.0 and head.max() <= 1.0


def test_the_tip_lands_under_a_two_axis_tilt_with_a_long_second_module():
    # Perspective bends the image of module 1's tip tangent away from the body's, and a long module
    # 2 carries that heading error to its tip (issue 12): the tip alignment must close it.
    from origami_arm_vs.sim.pinhole import CameraPose
    from origami_arm_vs.evaluation.user_metrics import user_metrics

    cfg = SimConfig(camera_pose=CameraPose(tilt_deg=18.0, pan_deg=-16.0, distance_mm=560.0), pixel_noise_px=0.5,
                    latency_s=(0.1, 0.1), dead_band_mm_s=0.2, offset_error=(0.2, -0.2), seed=21)
    sim = ArmSimulator(cfg)
    goal = goal_from_shape(sim, [(95.0, 0.5), (200.0, 0.5)])
    rec = run_closed_loop(sim, goal, LoopConfig())
    s_star = rec.targets[:, 0]
    assert s_star[1] >= 250.0 and s_star[1] >= 1.6 * s_star[0], s_star   # the rig the issue asks for
    u = user_metrics(rec, cfg)
    print(f"\ntwo-axis tilt: tip {u['ee_err_px']:.2f} px, {u['heading_err_deg']:.2f} deg; "
          f"module 2 s* = {s_star[1]:.0f} px")
    assert rec.failure is None and u["converged"]
    assert u["ee_err_px"] <= 2.0 and u["heading_err_deg"] <= 1.0


def _seed_9_run(_):
    sim = ArmSimulator(SimConfig(pixel_noise_px=0.5, seed=9))
    return run_closed_loop(sim, goal_from_shape(sim, [(140.0, 0.3), (150.0, 0.4)]), LoopConfig())


def test_deterministic_for_a_seed():
    # The two runs go to two fresh processes (at the same time): equal results then also rule out
    # state carried over inside one interpreter.
    a, b = _in_pool(_seed_9_run, [0, 1])
    assert np.array_equal(a.v, b.v) and np.array_equal(a.f_meas, b.f_meas, equal_nan=True)


def test_unreachable_goal_is_reported_not_raised():
    sim = ArmSimulator(SimConfig())
    rec = run_closed_loop(sim, Pose(640.0, 715.0, 1.57), LoopConfig())
    assert rec.failure and "too_far" in rec.failure
    assert compute_metrics(rec)["features_converged"] is False


def test_measurement_stamps_trail_the_control_time_by_the_camera_latency(acceptance):
    rec, _ = acceptance[0][0]
    ok = np.isfinite(rec.meas_stamp)
    lag = rec.t[ok] - rec.meas_stamp[ok]
    assert ok.mean() > 0.5 and np.all(lag >= 0.0)
    # 100 ms delivery latency plus up to a frame (33 ms) and a control period of frame averaging.
    assert 0.09 < np.median(lag) < 0.25, np.median(lag)
