"""Scenario files: the shipped ones load, typos are errors, goal forms, random goals."""
import pathlib

import pytest

from origami_arm_vs.errors import ConfigurationError
from origami_arm_vs.model.obstacles import CircleObstacle
from origami_arm_vs.evaluation.scenario import load_scenario, random_reachable_goals, scenario_from_dict
from origami_arm_vs.sim.simulator import SimConfig

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"


@pytest.mark.parametrize("path", sorted(CONFIG.glob("scenario_*.yaml")), ids=lambda p: p.name)
def test_shipped_scenarios_load(path):
    sc = load_scenario(path)
    assert sc.goals and all(0 < g.u < sc.sim.intrinsics.width and 0 < g.v < sc.sim.intrinsics.height
                            for g in sc.goals)


def test_at_least_three_examples_and_the_paper_s_shape():
    names = {load_scenario(p).name for p in CONFIG.glob("scenario_*.yaml")}
    assert "s_shape_right" in names and len(names) >= 3
    s = load_scenario(CONFIG / "scenario_s_shape.yaml")
    assert s.goals[0].u > s.sim.intrinsics.cx  # on the right of the workspace


@pytest.mark.parametrize("bad", [
    {"goal": {"u_px": 1, "v_px": 2, "heading_deg": 3}, "simulator": {"pixel_nosie_px": 1}},
    {"goal": {"u_px": 1, "v_px": 2, "heading_deg": 3}, "controler": {}},
    {"goal": {"u_px": "x", "v_px": 2, "heading_deg": 3}},
    {"goal": {"u": 1}},
    {"goal": {"u_px": 1, "v_px": 2, "heading_deg": 3}, "obstacles": [{"square": [1, 2]}]},
    {"goal": {"u_px": 1, "v_px": 2, "heading_deg": 3}, "controller": {"servo": {"eta": 3}}},
])
def test_mistakes_are_configuration_errors(bad):
    with pytest.raises(ConfigurationError):
        scenario_from_dict(bad)


def test_missing_or_broken_file(tmp_path):
    with pytest.raises(ConfigurationError, match="does not exist"):
        load_scenario(tmp_path / "nope.yaml")
    p = tmp_path / "bad.yaml"
    p.write_text("goal: [unclosed\n")
    with pytest.raises(ConfigurationError, match="not valid YAML"):
        load_scenario(p)


def test_pixel_goal_and_obstacles():
    sc = scenario_from_dict({"goal": {"u_px": 700, "v_px": 400, "heading_deg": 90},
                             "obstacles": [{"circle": [600, 300, 20]}], "clearance_px": 5})
    assert sc.goals[0].v == 400 and isinstance(sc.obstacles[0], CircleObstacle) and sc.clearance_px == 5


def test_random_goals_are_deterministic_and_inside_the_image():
    a = random_reachable_goals(SimConfig(), 5, seed=3)
    b = random_reachable_goals(SimConfig(), 5, seed=3)
    assert a == b and len(a) == 5
    assert random_reachable_goals(SimConfig(), 5, seed=4) != a
