"""The launcher's command line without ROS: usage errors, goal parsing, and that it imports no ROS."""
import ast
import pathlib
import subprocess
import sys

import pytest

from origami_arm_vs.runtime import launch, profiles

PY = sys.executable
ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("module", ["launch", "profiles", "environment", "converge"])
def test_launcher_modules_have_no_top_level_ros_import(module):
    tree = ast.parse((ROOT / "origami_arm_vs" / "runtime" / f"{module}.py").read_text())
    top = []
    for node in tree.body:  # module-level statements only; imports inside functions are fine
        if isinstance(node, ast.Import):
            top += [a.name.split(".")[0] for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            top.append(node.module.split(".")[0])
    assert not set(top) & {"rclpy", "std_msgs", "geometry_msgs", "launch", "launch_ros"}


def test_unknown_node_name_is_a_clear_usage_error(capsys):
    assert launch.main(["--only", "arc_fitter,bogus"]) == 2
    err = capsys.readouterr().err
    assert "bogus" in err and "servo_controller" in err and "Traceback" not in err
    assert launch.main(["--skip", "nope"]) == 2
    assert "nope" in capsys.readouterr().err


def test_unknown_node_name_from_the_command_line():
    res = subprocess.run([PY, "-m", "origami_arm_vs.runtime.launch", "--only", "bogus"], cwd=ROOT,
                         capture_output=True, text=True, timeout=20)
    assert res.returncode == 2
    assert "unknown node name(s) bogus" in res.stderr and "Traceback" not in res.stderr


def test_missing_node_module_is_reported_without_a_traceback(monkeypatch, capsys):
    monkeypatch.setattr(profiles, "NODE_PACKAGE", "origami_arm_vs._no_such_nodes")
    assert launch.main(["--profile", "sim"]) == 2
    err = capsys.readouterr().err
    assert "not available yet" in err and "arm_simulator" in err and "Traceback" not in err


def test_bad_goal_is_a_usage_error(capsys):
    assert launch.main(["--goal", "1,2"]) == 2
    assert "u,v,yaw_deg" in capsys.readouterr().err
    assert launch.main(["--help"]) == 0


def test_goal_parsing():
    assert launch.parse_goal("320, 240.5, -30") == (320.0, 240.5, -30.0)
    for bad in ("1,2", "a,b,c", "1,2,nan"):
        with pytest.raises(ValueError):
            launch.parse_goal(bad)


def test_respawn_of_a_node_not_started_is_a_usage_error(capsys):
    from origami_arm_vs.runtime.launch import main

    assert main(["--only", "arc_fitter", "--respawn", "servo_controller"]) == 2
    assert "servo_controller" in capsys.readouterr().err


def test_a_bad_module_count_is_a_usage_error(capsys):
    assert launch.main(["--modules", "0"]) == 2
    err = capsys.readouterr().err
    assert "--modules" in err and "[1, 16]" in err and "Traceback" not in err
