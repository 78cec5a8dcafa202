"""The headline bench (origami_arm_vs/evaluation/headline.py): headline.json has exactly issue 12's
schema (plus issue 16's N-module section, rows of the same keys), counts IK-refused goals as not
converged, and the README table is built from its values."""
import json
import math

import numpy as np
import pytest

from origami_arm_vs.evaluation.headline import (CONTROLLERS, ROW_KEYS, SPEEDS, STAT_KEYS, HeadlineConfig,
                                                _MirroredRestart, headline_doc, headline_row, modules_doc,
                                                modules_table, readme_table, rolled_rig, run_headline, run_job)
from origami_arm_vs.control.grow import JacobianRestart
from origami_arm_vs.evaluation.report import update_readme
from origami_arm_vs.evaluation.ik_bench import table as ik_table
from origami_arm_vs.evaluation.sim_speed import modules_table as loop_table
from origami_arm_vs.sim.loop import LoopConfig
from origami_arm_vs.sim.rig_family import FamilyRanges, draw_rig

ISSUE_SCHEMA_ROW = {"controller": "ours", "speed": 1.0, "goals": 50, "converged": 49,
                    "ee_err_px": {"median": 0.0, "worst": 0.0}, "heading_err_deg": {"median": 0.0, "worst": 0.0},
                    "body_dev_px": {"median": 0.0, "worst": 0.0}, "bend_overshoot_pct": {"median": 0.0, "worst": 0.0},
                    "corridor_runs": 27, "corridor_contacts": 0, "ik_refused": 0}


def _run(k, controller="ours", speed=1.0, converged=True, ik_refused=False, ee=1.0, corridor=False, contacts=None):
    r = {"index": k, "controller": controller, "speed": speed, "corridor": corridor, "converged": converged,
         "ik_refused": ik_refused, "contacts": contacts, "wall_time_s": 1.0, "cpu_time_s": 1.0}
    if ik_refused:   # as user_metrics reports a refused goal: nothing measured
        r.update({key: None for key in STAT_KEYS + ("final_body_dev_px",)})
        r["failure"] = "unreachable goal (too_far): ..."
    else:
        r.update({"ee_err_px": ee, "heading_err_deg": ee / 10, "body_dev_px": 2 * ee, "bend_overshoot_pct": ee,
                  "final_body_dev_px": ee})
    return r


def _check_schema(doc):
    # The issue 12 keys in their order, then the optional pipeline, N-module section and IK table in theirs.
    keys = list(doc)
    optional = ["pipeline", "modules", "ik", "loop_by_modules"]
    assert keys[:3] == ["family", "seed", "rows"] and keys[3:] == [k for k in optional if k in keys[3:]], keys
    for key, v in doc.get("pipeline", {}).items():
        values = v.values() if isinstance(v, dict) else [v]
        assert all(isinstance(x, float) and x > 0 for x in values), (key, v)
    if "modules" in doc:
        section = doc["modules"]
        assert list(section) == ["n_modules", "goals", "rows"]
        assert type(section["n_modules"]) is int and type(section["goals"]) is int
        assert all(r["speed"] == 1.0 and r["goals"] == section["goals"] and r["corridor_runs"] == 0
                   for r in section["rows"])
        _check_rows(section["rows"])
    _check_rows(doc["rows"])
    json.dumps(doc, allow_nan=False)   # strict JSON


def _check_rows(rows):
    for row in rows:
        assert set(row) == set(ISSUE_SCHEMA_ROW) and tuple(row) == ROW_KEYS
        for key, example in ISSUE_SCHEMA_ROW.items():
            if isinstance(example, dict):
                assert set(row[key]) == {"median", "worst"}
                assert all(v is None or isinstance(v, float) for v in row[key].values())
            elif key == "controller":
                assert row[key] in CONTROLLERS
            else:
                assert type(row[key]) is type(example), key


def test_a_row_counts_refused_goals_as_not_converged_and_says_how_many():
    runs = [_run(0, ee=0.5), _run(1, ee=2.5), _run(2, ik_refused=True, converged=False),
            _run(3, converged=False, ee=9.0), _run(4, ik_refused=True, converged=False)]
    corridor = [_run(0, corridor=True, contacts=0), _run(1, corridor=True, contacts=2),
                _run(2, corridor=True, contacts=None, ik_refused=True, converged=False),
                _run(3, corridor=True, contacts=1)]
    row = headline_row("ours", 1.0, runs, corridor)
    assert row["goals"] == 5 and row["converged"] == 2 and row["ik_refused"] == 2
    assert row["ee_err_px"] == {"median": 2.5, "worst": 9.0}       # over the three measured runs
    assert row["heading_err_deg"]["worst"] == pytest.approx(0.9)
    assert row["body_dev_px"] == {"median": 5.0, "worst": 18.0}
    assert row["corridor_runs"] == 3 and row["corridor_contacts"] == 2   # the refused one is not judged


def test_headline_json_has_exactly_the_issue_schema_for_every_controller_and_speed():
    runs = [_run(k, c, f, ee=0.1 * (k + 1)) for k in range(3) for c in CONTROLLERS for f in SPEEDS]
    runs += [_run(0, c, f, corridor=True, contacts=0) for c in CONTROLLERS for f in SPEEDS]
    doc = headline_doc(FamilyRanges(), 0, runs)
    _check_schema(doc)
    assert doc["family"] == FamilyRanges().to_json() and doc["seed"] == 0
    assert {(r["controller"], r["speed"]) for r in doc["rows"]} == {(c, f) for c in CONTROLLERS for f in SPEEDS}
    assert len(doc["rows"]) == 9
    assert all(r["goals"] == 3 and r["corridor_runs"] == 1 for r in doc["rows"])


def test_the_pipeline_speeds_follow_the_rows_when_measured():
    doc = headline_doc(FamilyRanges(), 0, [_run(0)], ("ours",), (1.0,), pipeline={"sim_speed_x_realtime": 123.4})
    assert list(doc) == ["family", "seed", "rows", "pipeline"]
    assert doc["pipeline"] == {"sim_speed_x_realtime": 123.4}
    assert "pipeline" not in headline_doc(FamilyRanges(), 0, [_run(0)], ("ours",), (1.0,))


def test_the_module_section_has_a_row_of_the_same_keys_per_controller_from_its_own_runs_only():
    main = [_run(k, c, f, ee=0.1) for k in range(4) for c in CONTROLLERS for f in SPEEDS]
    three = [_run(0, c, ee=1.0 + i) for i, c in enumerate(CONTROLLERS)]
    three += [_run(1, c, ee=5.0 + i, converged=False) for i, c in enumerate(CONTROLLERS)]
    three += [_run(2, c, ik_refused=True, converged=False) for c in CONTROLLERS]
    section = modules_doc(3, 3, three)
    doc = json.loads(json.dumps(headline_doc(FamilyRanges(), 0, main, modules=section)))
    _check_schema(doc)
    assert list(doc) == ["family", "seed", "rows", "modules"]
    assert doc["rows"] == headline_doc(FamilyRanges(), 0, main)["rows"]   # the 2-module rows are untouched
    rows = doc["modules"]["rows"]
    assert doc["modules"]["n_modules"] == 3 and [r["controller"] for r in rows] == list(CONTROLLERS)
    assert [(r["goals"], r["converged"], r["ik_refused"]) for r in rows] == [(3, 1, 1)] * 3
    assert [r["ee_err_px"] for r in rows] == [{"median": 3.0 + i, "worst": 5.0 + i} for i in range(3)]
    table = modules_table(doc["modules"])
    assert len(table.splitlines()) == 2 + 3 and "| 1/3 (1) | 4.00 / 6.00 |" in table.splitlines()[3]
    assert "modules" not in headline_doc(FamilyRanges(), 0, main)
    assert not HeadlineConfig(modules_goals=0).modules_on and not HeadlineConfig(modules_section=0).modules_on


def test_a_row_with_nothing_measured_has_null_statistics_not_nan():
    doc = headline_doc(FamilyRanges(), 0, [_run(0, ik_refused=True, converged=False)], ("ours",), (1.0,))
    _check_schema(doc)
    assert doc["rows"][0]["ee_err_px"] == {"median": None, "worst": None}
    assert doc["rows"][0]["converged"] == 0 and doc["rows"][0]["ik_refused"] == 1


def test_the_readme_table_is_built_from_the_json_values(tmp_path):
    runs = [_run(0, c, f, ee=1.234 + i + j) for i, c in enumerate(CONTROLLERS) for j, f in enumerate(SPEEDS)]
    doc = json.loads(json.dumps(headline_doc(FamilyRanges(), 0, runs)))   # as read back from headline.json
    doc["rows"][4]["ee_err_px"]["worst"] = 77.77       # a value only the file has
    doc["rows"][4]["converged"], doc["rows"][4]["goals"] = 3, 41
    table = readme_table(doc)
    lines = table.splitlines()
    assert len(lines) == 2 + 9 + 1                      # header, rule, 9 rows, the paper's row
    row = doc["rows"][4]
    line = lines[2 + 4]
    assert f"×{row['speed']:g}" in line and "77.77" in line and "3/41 (0)" in line
    assert f"{row['heading_err_deg']['median']:.2f}" in line
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- bench:headline -->\nold table\n<!-- /bench:headline -->\nrest\n")
    assert update_readme(readme, table, report_rel="doc/bench/headline.json")
    text = readme.read_text()
    assert "old table" not in text and table in text and "doc/bench/headline.json" in text
    assert text.startswith("intro\n") and text.endswith("rest\n")


def test_the_mirrored_j0_negates_the_curvature_row_of_the_mirrored_guess():
    nominal, mirrored = JacobianRestart(40.0), _MirroredRestart(40.0)
    J, Jm = nominal.guess(1.3, 120.0, 0.004), mirrored.guess(1.3, 120.0, 0.004)
    np.testing.assert_allclose(Jm[0], J[0])                                  # lengths: no handedness
    np.testing.assert_allclose(Jm[1], -nominal.guess(1.3, 120.0, -0.004)[1])
    assert np.all(np.sign(Jm[1]) == -np.sign(J[1]))                          # every curvature sign flipped


def test_a_camera_rolled_180_degrees_sees_the_goal_turned_about_the_principal_point():
    rig = draw_rig(FamilyRanges(), 0, 3)
    rolled = rolled_rig(rig)
    assert -180.0 <= rolled.sim.camera_pose.roll_deg <= 180.0
    assert math.cos(math.radians(rolled.sim.camera_pose.roll_deg - rig.sim.camera_pose.roll_deg)) == \
        pytest.approx(-1.0)
    k = rig.sim.intrinsics
    assert (rolled.goal.u, rolled.goal.v) == pytest.approx((2 * k.cx - rig.goal.u, 2 * k.cy - rig.goal.v), abs=1e-6)
    assert math.cos(rolled.goal.psi - rig.goal.psi) == pytest.approx(-1.0)


def test_a_run_that_raises_is_reported_and_not_converged():
    r = run_job((FamilyRanges(), 0, 0, "no_such_controller", 1.0, False, LoopConfig(), 2))
    assert r["converged"] is False and "no_such_controller" in r["error"]
    row = headline_row("no_such_controller", 1.0, [r], [])
    assert row["goals"] == 1 and row["converged"] == 0


@pytest.mark.slow
def test_a_short_bench_writes_the_schema_the_report_and_the_readme_table(tmp_path):
    # Two rigs, one speed, two 3-module rigs, runs cut at 14 s of simulated time: the files, not the numbers.
    cfg = HeadlineConfig(goals=2, workers=1, corridors=1, mirror_rigs=0, speeds=(1.0,),
                         loop=LoopConfig(max_time_s=14.0), sim_speed_goals=1, vision_frames=5,
                         modules_section=3, modules_goals=2, ik_goals=3, loop_modules_goals=1)
    out = tmp_path / "bench"
    headline = run_headline(cfg, out, log=lambda s: None)
    on_disk = json.loads((out / "headline.json").read_text())
    assert on_disk == json.loads(json.dumps(headline))
    _check_schema(on_disk)
    assert set(on_disk["pipeline"]) == {"sim_speed_x_realtime", "aruco_720p_ms"}
    assert set(on_disk["pipeline"]["aruco_720p_ms"]) == {"full", "window"}
    assert [(r["controller"], r["goals"]) for r in on_disk["rows"]] == [(c, 2) for c in CONTROLLERS]
    results = json.loads((out / "headline_results.json").read_text())
    assert len(results["runs"]) == 2 * 3 + 3 and all("cpu_time_s" in r for r in results["runs"])
    assert all(len(r["rig"]["offset_error"]) == 2 for r in results["runs"] if not r["corridor"])
    section = on_disk["modules"]
    assert (section["n_modules"], section["goals"]) == (3, 2)
    assert [(r["controller"], r["goals"]) for r in section["rows"]] == [(c, 2) for c in CONTROLLERS]
    three = results["modules"]["runs"]
    assert [(r["index"], r["controller"]) for r in three] == [(k, c) for k in range(2) for c in CONTROLLERS]
    assert all(len(r["rig"]["offset_error"]) == 3 and "error" not in r for r in three)   # drawn with 3 modules, ran
    for name in ("headline.md", "headline_tip.png", "headline_body.png"):
        assert (out / name).stat().st_size > 0
    report = (out / "headline.md").read_text()
    assert readme_table(on_disk) in report
    assert "## 3 modules" in report and modules_table(section, results["modules"]["row_extras"]) in report
    ik = on_disk["ik"]   # the IK solve-time table, N = 2..5, every goal solved exactly
    assert ik["goals"] == 3 and [r["modules"] for r in ik["rows"]] == [2, 3, 4, 5]
    assert all(r["refused"] == 0 and r["worst_px"] < 0.5 and r["median_ms"] > 0 for r in ik["rows"]), ik
    assert "## IK solve time against the number of modules" in report and ik_table(ik["rows"]) in report
    by_n = on_disk["loop_by_modules"]
    assert by_n["goals"] == 1 and [r["modules"] for r in by_n["rows"]] == [2, 3, 4, 5]
    assert all(r["cpu_ms_per_sim_s"] > 0 for r in by_n["rows"]) and loop_table(by_n["rows"]) in report
