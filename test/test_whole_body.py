"""Baseline (b), the whole-body direct shape servo (origami_arm_vs/evaluation/whole_body.py): its
truth tape delivers each frame's own instant, its start is ours' start, and it servos an easy rig
onto the goal (or says why not)."""
import math

import numpy as np
import pytest

from origami_arm_vs.errors import ConfigurationError
from origami_arm_vs.evaluation.user_metrics import user_metrics
from origami_arm_vs.evaluation.whole_body import (TruthTape, WholeBodyConfig, run_whole_body, settle_and_plan,
                                                  whole_body_deviation)
from origami_arm_vs.model.arc import Pose
from origami_arm_vs.evaluation.scenario import goal_from_shape
from origami_arm_vs.sim.loop import LoopConfig, run_closed_loop
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig


def test_each_frame_gets_the_truth_of_its_own_capture_not_of_its_arrival():
    # No corner noise: a frame's corners are exactly the true corners at its capture instant.
    sim = ArmSimulator(SimConfig(pixel_noise_px=0.0, latency_s=(0.1, 0.15), camera_rate_hz=23.0))
    tape = TruthTape(sim)
    moving = []
    for _ in range(30):   # 3 s, every channel moving; each frame looked up when it arrives, as the run does
        tape.step(np.array([5.0, 3.0, 4.0, 6.0]), 0.1)
        for f in sim.poll_frames():
            gt = tape.at(f.stamp)
            assert gt is not None, f"no truth for the frame captured at {f.stamp}"
            assert gt.stamp == pytest.approx(f.stamp, abs=1e-9)
            np.testing.assert_allclose(gt.ee_marker_corners_px, f.ee_corners_px, atol=1e-9)
            moving += [f] if f.stamp > 0.3 else []
    assert len(moving) > 40
    # The truth of now (what a zero-latency tape would give) is off by the motion over the latency.
    now = sim.ground_truth()
    assert np.max(np.abs(now.ee_marker_corners_px - moving[-1].ee_corners_px)) > 0.5


def test_the_speed_factor_scales_gain_and_cap_and_a_frozen_run_does_not_learn():
    base = LoopConfig()
    two = WholeBodyConfig(base, 2.0).servo_config()
    assert two.gain == pytest.approx(2.0 * base.servo.gain)
    assert two.v_max_mm_s == pytest.approx(2.0 * base.servo.v_max_mm_s)
    assert two.eta == base.servo.eta
    frozen = WholeBodyConfig(LoopConfig(freeze_jacobian=True)).servo_config()
    assert frozen.eta == 0.0
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ConfigurationError):
            WholeBodyConfig(base, bad)


def test_a_goal_out_of_reach_is_refused_as_the_loop_refuses_it():
    sim = ArmSimulator(SimConfig())
    rec = run_whole_body(sim, Pose(1200.0, 40.0, 0.0))
    assert rec.failure.startswith("unreachable goal")
    m = user_metrics(rec, sim.config)
    assert m["ik_refused"] is True and m["converged"] is False


def test_the_start_is_ours_start():
    # Same settle, same estimator, same IK: the desired curve the whole-body servo aims at is the
    # one ours plans for the same rig (a loop stopped just after its plan).
    cfg = SimConfig(pixel_noise_px=0.3, camera_rate_hz=20.0)
    goal = goal_from_shape(ArmSimulator(cfg), [(150.0, 0.5), (140.0, -0.4)])
    setup = settle_and_plan(ArmSimulator(cfg), goal, LoopConfig())
    ours = run_closed_loop(ArmSimulator(cfg), goal, LoopConfig(max_time_s=2.3))
    assert setup.refusal is None
    for a, b in zip(setup.ik.best.arcs, ours.desired):
        assert (a.base.u, a.base.v, a.base.psi, a.s, a.kappa) == pytest.approx(
            (b.base.u, b.base.v, b.base.psi, b.s, b.kappa), rel=1e-9, abs=1e-9)


@pytest.mark.slow
def test_on_an_easy_rig_every_module_moves_at_once_and_the_tip_lands_on_the_goal():
    cfg = SimConfig(pixel_noise_px=0.2, latency_s=(0.08, 0.12), offset_error=(0.1, -0.1))
    goal = goal_from_shape(ArmSimulator(cfg), [(150.0, 0.5), (140.0, -0.4)])
    rec = run_whole_body(ArmSimulator(cfg), goal)
    m = user_metrics(rec, cfg)
    assert m["converged"], f"not converged: {rec.failure}; tip {m['ee_err_px']} px, {m['heading_err_deg']}°"
    assert m["ee_err_px"] <= 3.0 and m["heading_err_deg"] <= 1.0
    # Both modules were activated together and both grew from the first seconds on.
    assert len(rec.switch_times) == 2 and rec.switch_times[0] == rec.switch_times[1]
    assert np.all(rec.active == 1)
    early = (rec.t > rec.switch_times[0] + 2.0) & (rec.t < rec.switch_times[0] + 3.0)
    grown = rec.tendon_mm[early].max(axis=0) - rec.tendon_mm[0]
    assert np.all(grown.max(axis=1) > 3.0), f"a module did not move in the first seconds: {grown}"
    d = whole_body_deviation(rec, cfg)
    # The first cycle is one of the cycles the user metric's maximum is taken over.
    assert 0.0 <= d["start_body_dev_px"] <= m["body_dev_px"] + 1e-9
    assert d["chained_body_dev_px"] is not None and d["chained_body_dev_px"] >= 0.0
