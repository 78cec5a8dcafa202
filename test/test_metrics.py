"""Metric definitions on hand-made records whose answers are known by construction."""
import numpy as np
import pytest

from origami_arm_vs.model.arc import Arc, Pose
from origami_arm_vs.sim.loop import RunRecord
from origami_arm_vs.evaluation.metrics import MetricConfig, compute_metrics, summarize


def record_one_module(s_true, k_true, t, s_star=200.0, k_star=0.004, growing_until=5.0, dev=None):
    n = len(t)
    rec = RunRecord(goal=Pose(0, 0, 0), base=Pose(0, 0, 0), targets=np.array([[s_star, k_star]]),
                    desired=(Arc(Pose(0, 0, 0), s_star, k_star),), px_per_mm=1.0)
    rec.t = np.asarray(t, dtype=float)
    rec.active = np.zeros(n, dtype=int)
    rec.true_features = np.stack([s_true, k_true], axis=1)[:, None, :]
    rec.f_meas = rec.true_features[:, 0, :].copy()
    rec.f_ref = np.tile([s_star, k_star], (n, 1))
    rec.growing = rec.t < growing_until
    rec.deviation_px = np.zeros(n) if dev is None else np.asarray(dev, dtype=float)
    rec.noise = np.tile([0.001, 0.005], (n, 1))
    rec.switch_times = [0.0]
    rec.done_time = float(rec.t[-1]) - 3.0
    return rec


def test_step_with_known_overshoot_settling_and_steady_state():
    t = np.arange(0.0, 20.0, 0.1)
    s = np.where(t < 5, 100 + 22 * t, np.where(t < 8, 210.0, 201.0))  # peaks at 210: 10 % of a 100 px step
    k = np.where(t < 5, 0.004 * t / 5, 0.004)
    m = compute_metrics(record_one_module(s, k, t))
    mm = m["modules"][0]
    assert mm["overshoot_s_pct"] == pytest.approx(10.0)
    assert mm["overshoot_kappa_pct"] == pytest.approx(0.0)
    assert mm["steady_state_error_s_pct"] == pytest.approx(0.5)
    # Inside the 1 % band from t = 8 s; the reference stopped at 5 s.
    assert mm["settling_time_s"] == pytest.approx(3.0, abs=1e-9)
    assert m["features_converged"] is True


def test_small_step_is_skipped_not_divided_by_noise():
    t = np.arange(0.0, 10.0, 0.1)
    s = np.full_like(t, 200.0)
    k = np.full_like(t, 0.004)  # already at the target curvature: step 0
    mm = compute_metrics(record_one_module(s, k, t))["modules"][0]
    assert mm["overshoot_s_pct"] is None and mm["overshoot_kappa_pct"] is None


def test_steady_state_outside_band_is_not_converged():
    t = np.arange(0.0, 10.0, 0.1)
    s = np.full_like(t, 204.0)  # 2 % long
    k = np.full_like(t, 0.004)
    m = compute_metrics(record_one_module(s, k, t))
    assert m["modules"][0]["in_band"] is False and m["features_converged"] is False


def test_bending_error_metric_is_kappa_times_s_star():
    t = np.arange(0.0, 10.0, 0.1)
    mm = compute_metrics(record_one_module(np.full_like(t, 200.0), np.full_like(t, 0.004 + 5e-5), t))["modules"][0]
    assert mm["steady_state_error_theta_rad"] == pytest.approx(5e-5 * 200.0)


def test_deviation_window_starts_when_curvature_first_matches():
    t = np.arange(0.0, 10.0, 0.1)
    s = np.full_like(t, 200.0)
    k = np.where(t < 2.0, 0.0, 0.004)  # matches from t = 2
    dev = np.where(t < 2.0, 50.0, 4.0)  # large deviation only before the match
    mm = compute_metrics(record_one_module(s, k, t, dev=dev))["modules"][0]
    assert mm["deviation_max_px"] == pytest.approx(4.0)
    assert mm["deviation_max_pct"] == pytest.approx(2.0)
    assert mm["curvature_matched_at_s"] == pytest.approx(2.0)


def test_summary_median_worst_and_undefined_counts():
    a = {"converged": True,
         "modules": [{"reached": True, "steady_state_error_s_pct": -0.4, "overshoot_kappa_pct": None}]}
    b = {"converged": False,
         "modules": [{"reached": True, "steady_state_error_s_pct": 0.2, "overshoot_kappa_pct": 3.0}]}
    s = summarize([a, b])
    assert s["goals"] == 2 and s["converged"] == 1
    assert s["steady_state_error_s_pct"]["worst"] == pytest.approx(0.4)
    assert s["steady_state_error_s_pct"]["median"] == pytest.approx(0.3)
    assert s["overshoot_kappa_pct"] == {"median": 3.0, "worst": 3.0, "count": 1, "undefined": 1}


def test_empty_record_is_not_converged():
    rec = RunRecord(goal=Pose(0, 0, 0), base=Pose(0, 0, 0), targets=np.zeros((2, 2)), desired=(), px_per_mm=1.0)
    rec.failure = "unreachable goal"
    m = compute_metrics(rec, MetricConfig())
    assert m["features_converged"] is False and m["failure"] == "unreachable goal"
