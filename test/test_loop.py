"""Closed loop in one process: the core issue's acceptance run and the module switch.

The acceptance numbers are those of config/scenario_acceptance.yaml (20 random reachable goals,
tilt 15°, σ = 0.5 px, 100 ms latency, 0.2 mm/s dead band, J0 50 % off, tendon offsets 20 % off).
The run takes ~30 s on one core; it is computed once per session.
"""
import pathlib

import numpy as np
import pytest

from origami_arm_vs.model.arc import Pose
from origami_arm_vs.sim.loop import LoopConfig, run_closed_loop
from origami_arm_vs.evaluation.metrics import compute_metrics, summarize
from origami_arm_vs.evaluation.scenario import goal_from_shape, load_scenario
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig

pytestmark = pytest.mark.slow

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"


@pytest.fixture(scope="module")
def acceptance():
    from dataclasses import replace

    sc = load_scenario(CONFIG / "scenario_acceptance.yaml")
    assert len(sc.goals) == 20
    runs = []
    for k, goal in enumerate(sc.goals):
        rec = run_closed_loop(ArmSimulator(replace(sc.sim, seed=sc.sim.seed + 1000 * k)), goal, sc.loop)
        runs.append((rec, compute_metrics(rec)))
    summary = summarize([m for _, m in runs])
    print("\nacceptance summary:", summary)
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
    # Module 1's channels are held while module 2 grows.
    assert np.all(rec.v[rec.active == 1][:, :2] == 0.0)


def test_deterministic_for_a_seed():
    def once():
        sim = ArmSimulator(SimConfig(pixel_noise_px=0.5, seed=9))
        return run_closed_loop(sim, goal_from_shape(sim, [(140.0, 0.3), (150.0, 0.4)]), LoopConfig())
    a, b = once(), once()
    assert np.array_equal(a.v, b.v) and np.array_equal(a.f_meas, b.f_meas, equal_nan=True)


def test_unreachable_goal_is_reported_not_raised():
    sim = ArmSimulator(SimConfig())
    rec = run_closed_loop(sim, Pose(640.0, 715.0, 1.57), LoopConfig())
    assert rec.failure and "too_far" in rec.failure
    assert compute_metrics(rec)["converged"] is False


def test_measurement_stamps_trail_the_control_time_by_the_camera_latency(acceptance):
    rec, _ = acceptance[0][0]
    ok = np.isfinite(rec.meas_stamp)
    lag = rec.t[ok] - rec.meas_stamp[ok]
    assert ok.mean() > 0.5 and np.all(lag >= 0.0)
    # 100 ms delivery latency plus up to a frame (33 ms) and a control period of frame averaging.
    assert 0.09 < np.median(lag) < 0.25, np.median(lag)
