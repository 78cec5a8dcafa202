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
