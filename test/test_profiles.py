"""The node sets of the profiles and the child specs a launch starts (no ROS)."""
import sys

import pytest

from origami_arm_vs.runtime import profiles


def test_select_nodes():
    assert profiles.select_nodes("sim") == profiles.PROFILES["sim"]
    assert profiles.select_nodes("rig", skip="tendon_driver,camera_capture") == [
        "marker_tracker", "arc_fitter", "reference_generator", "servo_controller", "reference_tool"]
    assert profiles.select_nodes("sim", only="reference_tool") == ["reference_tool"]
    with pytest.raises(profiles.LaunchError, match="no nodes left"):
        profiles.select_nodes("sim", only="arc_fitter", skip="arc_fitter")
    for nodes in profiles.PROFILES.values():
        assert set(nodes) <= set(profiles.ALL_NODES)


def test_specs_run_each_node_with_the_params_file(tmp_path):
    params = tmp_path / "p.yaml"
    specs = profiles.build_specs(["arc_fitter"], params, goal=(-10.0, 5.0, 90.0), watch=True)
    assert specs[0].argv == (sys.executable, "-m", "origami_arm_vs.nodes.arc_fitter",
                             "--ros-args", "--params-file", str(params))
    assert specs[1].argv[-1] == "--send-goal=-10.0,5.0,90.0" and specs[1].oneshot
    assert specs[2].argv[-1] == "--watch" and specs[2].oneshot


def test_respawn_option_marks_only_the_named_nodes(tmp_path):
    specs = profiles.build_specs(["arc_fitter", "servo_controller"], tmp_path / "p.yaml", respawn=["arc_fitter"])
    assert {s.name: s.respawn for s in specs} == {"arc_fitter": True, "servo_controller": False}
