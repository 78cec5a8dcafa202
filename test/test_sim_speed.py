"""evaluation/sim_speed: what the speed benchmark computes (its numbers are printed, not judged here)."""
from origami_arm_vs.evaluation.sim_speed import measure_sim_speed, modules_table, speed_by_modules


def test_the_speed_is_simulated_seconds_over_cpu_seconds():
    res = measure_sim_speed(goals=1)
    (sim_s, cpu_s), = res["per_goal"]
    assert res["sim_time_s"] == sim_s > 10.0 and res["cpu_time_s"] == cpu_s > 0.0
    assert res["sim_speed_x_realtime"] == sim_s / cpu_s
    assert res["cpu_ms_per_sim_s"] == 1e3 * cpu_s / sim_s


def test_the_growth_of_cost_rows_run_arms_of_each_size_to_their_goals():
    rows = speed_by_modules(modules=(2, 3), goals=1)
    assert [r["modules"] for r in rows] == [2, 3]
    for r in rows:
        assert r["converged"] == 1 and r["failures"] == [], r
        assert r["cpu_ms_per_sim_s"] == 1e3 * r["cpu_time_s"] / r["sim_time_s"] > 0.0
    text = modules_table(rows)
    assert text.count("\n") == 3 and "| 3 | 1 | 1 |" in text
