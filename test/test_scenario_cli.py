"""The scenario command as a user runs it: a separate process, files written, exit codes."""
import json
import os
import pathlib
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

ROOT = pathlib.Path(__file__).resolve().parents[1]


def run_cli(*args, timeout=240):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "origami_arm_vs.evaluation.scenario_cli", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_runs_a_scenario_and_writes_metrics_and_plots(tmp_path):
    pytest.importorskip("matplotlib")
    r = run_cli("config/scenario_c_shape_left.yaml", "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "run folder:" in r.stdout
    doc = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert doc["summary"]["converged"] == 1 and doc["goals"][0]["converged"] is True
    for name in ("features_module1.png", "features_module2.png", "shapes.png", "commands.png"):
        png = tmp_path / "run" / "goal_00" / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_scenario_is_a_message_not_a_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("goal: {u_px: 1, v_px: 2, heading_deg: 3}\nsimulator: {pixel_nosie_px: 1}\n")
    r = run_cli(str(bad), "--no-plots", "--out", str(tmp_path / "run"))
    assert r.returncode == 2
    assert "pixel_nosie_px" in r.stderr and "Traceback" not in r.stderr


def test_unreachable_goal_exits_non_zero(tmp_path):
    sc = tmp_path / "far.yaml"
    sc.write_text("goal: {u_px: 640, v_px: 715, heading_deg: 90}\n")
    r = run_cli(str(sc), "--no-plots", "--out", str(tmp_path / "run"))
    assert r.returncode == 1 and "too_far" in r.stdout


def test_the_three_module_scenario_converges_on_its_true_tip(tmp_path):
    """Issue 16's acceptance command: exit 0, and the user's measure (the true tip) on the goal."""
    r = run_cli("config/scenario_three_modules.yaml", "--no-plots", "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads((tmp_path / "run" / "metrics.json").read_text())
    (goal,) = doc["goals"]
    assert goal["converged"] is True and len(goal["modules"]) == 3, goal.keys()
