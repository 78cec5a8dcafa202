"""The functional core must not import rclpy or any message package (doc/design.md §5)."""
import ast
import pathlib

import pytest

PKG = pathlib.Path(__file__).resolve().parents[1] / "origami_arm_vs"
FORBIDDEN = ("rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "diagnostic_msgs", "std_srvs",
             "builtin_interfaces", "rosidl_runtime_py", "launch", "launch_ros", "origami_arm_vs_msgs")
# Node adapters and the launcher are the shell; everything else is core.
SHELL_DIRS = {"nodes"}
SHELL_FILES = {"launch.py", "graph_bench.py", "soak_run.py"}


def core_modules():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG)
        if rel.parts[0] in SHELL_DIRS or rel.name in SHELL_FILES:
            continue
        yield path


def imported_roots(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module.split(".")[0]


def test_there_are_core_modules():
    assert len(list(core_modules())) >= 8


@pytest.mark.parametrize("path", list(core_modules()), ids=lambda p: p.name)
def test_core_module_imports_no_ros(path):
    bad = sorted(set(imported_roots(path)) & set(FORBIDDEN))
    assert not bad, f"{path.name} imports {bad}; move that code into a node adapter"


def test_the_check_catches_an_import(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    import rclpy.node\n")
    assert "rclpy" in set(imported_roots(probe))
