"""The launch children's environment: discovery range, Fast DDS profile, domain id."""
import pytest

from origami_arm_vs.runtime import environment
from origami_arm_vs.runtime.profiles import LaunchError


def test_env_sets_localhost_for_sim_and_hil_unless_the_user_did():
    for profile in ("sim", "hil"):
        env, notes = environment.build_env(profile, {"PATH": "/bin"})
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert any("LOCALHOST" in n for n in notes)
    env, notes = environment.build_env("sim", {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert any("kept" in n for n in notes)
    env, _ = environment.build_env("rig", {})
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE" not in env


def test_env_points_fast_dds_at_the_package_profile():
    import xml.etree.ElementTree as ET

    env, notes = environment.build_env("sim", {})
    path = env[environment.FASTDDS_KEY]
    assert path.endswith("config/fastdds_localhost.xml") and any(path in n for n in notes)
    root = ET.parse(path).getroot()
    text = ET.tostring(root, encoding="unicode")
    # Images need a shared-memory segment larger than one 1280x720 bgr8 frame; UDP on loopback only.
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    assert int(root.find(".//f:segment_size", ns).text) >= 4 * 1280 * 720 * 3
    assert [a.text for a in root.iterfind(".//f:interfaceWhiteList/f:address", ns)] == ["127.0.0.1"], text
    env, _ = environment.build_env("rig", {})
    assert env[environment.FASTDDS_KEY].endswith("config/fastdds.xml")
    assert "interfaceWhiteList" not in open(env[environment.FASTDDS_KEY]).read()
    env, notes = environment.build_env("sim", {environment.FASTDDS_KEY: "/my/profile.xml"})
    assert env[environment.FASTDDS_KEY] == "/my/profile.xml" and any("kept" in n for n in notes)
    env, notes = environment.build_env("sim", {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    assert environment.FASTDDS_KEY not in env


def test_env_domain_id():
    env, notes = environment.build_env("sim", {"ROS_DOMAIN_ID": "3"}, domain_id=42)
    assert env["ROS_DOMAIN_ID"] == "42" and "ROS_DOMAIN_ID=42" in notes
    env, _ = environment.build_env("sim", {"ROS_DOMAIN_ID": "3"})
    assert env["ROS_DOMAIN_ID"] == "3"
    with pytest.raises(LaunchError):
        environment.build_env("sim", {}, domain_id=500)


def test_n_modules_comes_from_the_params_files_later_ones_winning(tmp_path):
    first, second = tmp_path / "a.yaml", tmp_path / "b.yaml"
    first.write_text("/**:\n  ros__parameters:\n    n_modules: 3\n")
    second.write_text("arm_simulator:\n  ros__parameters:\n    seed: 4\n")
    assert environment.n_modules([environment.default_params()]) == 2
    assert environment.n_modules([environment.default_params(), first, second]) == 3
    over = environment.modules_overlay(5, tmp_path)
    assert environment.n_modules([first, over]) == 5


@pytest.mark.parametrize("bad", [0, 17, "3", 2.5, True])
def test_a_bad_module_count_is_a_launch_error_naming_the_range(tmp_path, bad):
    with pytest.raises(LaunchError, match=r"\[1, 16\]"):
        environment.modules_overlay(bad, tmp_path)
    path = tmp_path / "bad.yaml"
    path.write_text(f"/**:\n  ros__parameters:\n    n_modules: {bad!r}\n")
    with pytest.raises(LaunchError, match=r"n_modules in the params files"):
        environment.n_modules([path])
