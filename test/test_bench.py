"""The benchmark's own computations on hand-made cases (the benchmark itself prints numbers; it is
not a timed test), and the baselines' behaviour on one quick goal."""
import numpy as np
import pytest

from origami_arm_vs.model.arc import Arc, Pose, distance_to_chain
from origami_arm_vs.evaluation.baselines import VARIANTS, variant_config
from origami_arm_vs.evaluation.bench import (OBSTACLE_GAP_PX, BenchConfig, control_summary, obstacle_summary,
                                             obstacles_beside_curve)
from origami_arm_vs.evaluation.report import headline_table, update_readme
from origami_arm_vs.errors import ConfigurationError
from origami_arm_vs.sim.loop import LoopConfig, RunRecord, run_closed_loop
from origami_arm_vs.evaluation.metrics import BODY_RADIUS_PX, collision_metrics, compute_metrics
from origami_arm_vs.control.reference import GrowingReference, ReferenceConfig
from origami_arm_vs.evaluation.scenario import goal_from_shape
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig


def _record(t, clearance=None, grown=None):
    rec = RunRecord(goal=Pose(0, 0, 0), base=Pose(0, 0, 0), targets=np.array([[200.0, 0.0]]),
                    desired=(Arc(Pose(0, 0, 0), 200.0, 0.0),), px_per_mm=1.0)
    rec.t = np.asarray(t, dtype=float)
    rec.clearance_px = None if clearance is None else np.asarray(clearance, dtype=float)
    rec.clearance_grown_px = None if grown is None else np.asarray(grown, dtype=float)
    return rec


def test_collisions_count_episodes_time_and_least_clearance():
    t = np.arange(8) * 0.1
    c = [20.0, 4.0, 3.0, 12.0, -2.0, 9.0, 4.9, 5.0]      # contact below 5 px: cycles 1, 2 | 4 | 6
    m = collision_metrics(_record(t, c, np.full(8, 30.0)))
    assert m["judged"] and m["collided"]
    assert m["episodes"] == 3
    assert m["contact_time_s"] == pytest.approx(0.4)
    assert m["min_clearance_px"] == pytest.approx(-2.0)
    assert m["grown"]["judged"] and not m["grown"]["collided"] and m["grown"]["episodes"] == 0


def test_collisions_contact_from_the_first_cycle_and_no_obstacles():
    m = collision_metrics(_record([0.0, 0.1, 0.2], [1.0, 1.0, 8.0]))
    assert m["episodes"] == 1 and m["collided"]
    none = collision_metrics(_record([0.0, 0.1], [np.nan, np.nan]))
    assert none["judged"] is False and none["collided"] is None
    assert BODY_RADIUS_PX == 5.0


def test_deviation_over_the_whole_phase_is_reported_beside_the_matched_one():
    t = np.arange(0.0, 10.0, 0.1)
    n = len(t)
    rec = RunRecord(goal=Pose(0, 0, 0), base=Pose(0, 0, 0), targets=np.array([[200.0, 0.004]]),
                    desired=(Arc(Pose(0, 0, 0), 200.0, 0.004),), px_per_mm=1.0)
    rec.t = t
    rec.active = np.zeros(n, dtype=int)
    k = np.where(t < 2.0, 0.0, 0.004)             # the curvature matches from t = 2 s
    rec.true_features = np.stack([np.full(n, 200.0), k], axis=1)[:, None, :]
    rec.f_meas = rec.true_features[:, 0, :].copy()
    rec.growing = t < 5.0
    rec.deviation_px = np.where(t < 2.0, 40.0, 4.0)   # 20 % of 200 px before, 2 % after
    rec.noise = np.tile([0.001, 0.005], (n, 1))
    rec.switch_times = [0.0]
    rec.done_time = 7.0
    mm = compute_metrics(rec)["modules"][0]
    assert mm["deviation_max_pct"] == pytest.approx(2.0)
    assert mm["deviation_phase_max_pct"] == pytest.approx(20.0)


def test_jump_reference_stands_at_the_target_from_the_start():
    ref = GrowingReference([(200.0, 0.003), (150.0, -0.002)], ReferenceConfig(jump=True))
    ref.start(1.0, 100.0)
    f, fdot, growing = ref.reference(1.0)
    assert np.allclose(f, [200.0, 0.003]) and not np.any(fdot) and growing is False
    grow = GrowingReference([(200.0, 0.003)], ReferenceConfig())
    grow.start(1.0, 100.0)
    assert grow.reference(2.0)[0][0] == pytest.approx(106.0)


def test_variant_configs_change_only_their_part():
    base = LoopConfig()
    ours = variant_config(base, "ours", 1.5)
    assert ours.reference.speed_px_s == pytest.approx(1.5 * base.reference.speed_px_s)
    assert not ours.freeze_jacobian and not ours.reference.jump
    frozen = variant_config(base, "frozen_jacobian", 2.0)
    assert frozen.freeze_jacobian and frozen.reference.speed_px_s == pytest.approx(2 * base.reference.speed_px_s)
    direct = variant_config(base, "direct", 2.0)
    assert direct.reference.jump and not direct.freeze_jacobian
    assert direct.servo == base.servo and direct.reference.window == base.reference.window
    with pytest.raises(ConfigurationError):
        variant_config(base, "magic")
    with pytest.raises(ConfigurationError):
        variant_config(base, "ours", 0.0)


def test_obstacles_sit_the_gap_beside_the_curve_and_clear_of_the_start():
    m1 = Arc(Pose(640.0, 700.0, -np.pi / 2), 200.0, 0.003)
    desired = (m1, Arc(m1.tip(), 180.0, -0.004))
    obs = obstacles_beside_curve(desired)
    assert len(obs) == 8                                   # 2 modules x 2 places x 2 sides
    for ob in obs:
        d = float(distance_to_chain(np.array([ob.centre]), desired)[0]) - ob.radius
        assert d == pytest.approx(OBSTACLE_GAP_PX, abs=0.5)
    # A start body through one disc removes that disc only.
    through = np.array([obs[0].centre])
    kept = obstacles_beside_curve(desired, through)
    assert len(kept) == 7 and obs[0] not in kept


def _fake_goal(k, conv, os_kappa, dev):
    mod = {"module": 1, "reached": True, "steady_state_error_s_pct": 0.1 * k, "steady_state_error_theta_rad": 0.001,
           "overshoot_s_pct": 1.0, "overshoot_kappa_pct": os_kappa, "settling_time_s": 2.0,
           "deviation_max_pct": dev, "deviation_mean_pct": dev / 2, "deviation_max_px": 4.0,
           "deviation_phase_max_pct": 2 * dev}
    run = {"converged": conv, "failure": None if conv else "did not converge", "modules": [mod],
           "sim_time_s": 40.0, "wall_time_s": 1.0}
    col = {"judged": True, "collided": k == 0, "episodes": int(k == 0), "contact_time_s": 0.1 * (k == 0),
           "min_clearance_px": 3.0 if k == 0 else 9.0,
           "grown": {"judged": True, "collided": False, "episodes": 0, "contact_time_s": 0.0, "min_clearance_px": 9.0}}
    return {"goal_index": k, "goal": {"u_px": 1, "v_px": 2, "heading_rad": 0},
            "runs": {key: run for key in ("ours@1", "ours@2", "frozen_jacobian@1", "frozen_jacobian@2", "direct@1")},
            "obstacles": {"discs": [[0, 0, 1]] * 3, "runs": {"ours": {**run, "collision": col},
                                                             "direct": {**run, "collision": col}}}}


def test_summaries_and_headline_on_hand_made_results(tmp_path):
    goals = [_fake_goal(0, True, 8.0, 1.0), _fake_goal(1, False, 12.0, 3.0), _fake_goal(2, True, None, 2.0)]
    ctl = control_summary(goals, (1.0, 2.0))
    s = ctl["ours@1"]
    assert s["converged"] == 2 and s["goals"] == 3
    assert s["overshoot_kappa_pct"]["above_7pct"] == 2 and s["overshoot_kappa_pct"]["above_10pct"] == 1
    assert s["overshoot_kappa_pct"]["judged"] == 2 and s["overshoot_kappa_pct"]["undefined"] == 1
    assert s["deviation_max_pct"]["worst"] == pytest.approx(3.0)
    assert ctl["direct@2"] == ctl["direct@1"]            # speed-independent: the same runs
    assert s["failures"] == ["did not converge"]
    ob = obstacle_summary(goals)
    assert ob["ours"]["judged"] == 3 and ob["ours"]["with_contact"] == 1 and ob["ours"]["discs"] == 9
    assert ob["ours"]["min_clearance_px"]["worst"] == pytest.approx(3.0)
    table = headline_table(ctl, (1.0, 2.0), 3)
    assert table.count("\n| ×") == 2 * len(VARIANTS) and "paper (published" in table
    readme = tmp_path / "README.md"
    readme.write_text("a\n<!-- bench:headline -->\nold\n<!-- /bench:headline -->\nb\n")
    assert update_readme(readme, table)
    text = readme.read_text()
    assert "old" not in text and table in text and text.startswith("a\n") and text.endswith("b\n")
    plain = tmp_path / "plain.md"
    plain.write_text("nothing here\n")
    assert not update_readme(plain, table)
    assert BenchConfig().goals >= 50


@pytest.mark.slow
def test_baselines_behave_as_named_on_one_goal():
    cfg = SimConfig(pixel_noise_px=0.2, seed=5)
    goal = goal_from_shape(ArmSimulator(cfg), [(150.0, 0.5), (140.0, -0.4)])
    runs = {v: run_closed_loop(ArmSimulator(cfg), goal, variant_config(LoopConfig(jacobian_gain_error=0.5), v))
            for v in VARIANTS}
    for v, rec in runs.items():
        assert rec.done_time is not None, (v, rec.failure)
    first = np.argmax(runs["direct"].active == 0)
    # (b): the reference is the final target from the first cycle; ours grows towards it.
    assert runs["direct"].f_ref[first, 0] == pytest.approx(runs["direct"].targets[0, 0])
    assert runs["ours"].f_ref[first, 0] < runs["ours"].targets[0, 0] - 10.0
    assert not np.any(runs["direct"].fdot_ref)
    # (a): J never leaves its initial guess; ours adapts.
    m1 = runs["frozen_jacobian"].active == 0
    assert np.allclose(runs["frozen_jacobian"].jacobian[m1], runs["frozen_jacobian"].initial_jacobians[0])
    assert not np.allclose(runs["ours"].jacobian[runs["ours"].active == 0][-1], runs["ours"].initial_jacobians[0])
