"""The pieces of the hil loop without ROS: the launcher's hil wiring and ArmSimulator.follow."""
import math

import numpy as np
import pytest
import yaml

from origami_arm_vs.runtime import profiles
from origami_arm_vs.errors import InvalidInputError
from origami_arm_vs.sim.simulator import ArmSimulator, SimConfig


def test_hil_setup_starts_the_emulator_first_and_points_driver_and_simulator_at_it(tmp_path):
    specs = profiles.build_specs(profiles.select_nodes("hil"), tmp_path / "params.yaml", goal=(1.0, 2.0, 3.0))
    out = profiles.hil_setup(specs, tmp_path)
    assert out[0].name == profiles.EMULATOR_CHILD
    assert out[0].argv[1:] == ("-m", "origami_arm_vs.driver.emulator", "--link", str(tmp_path / "tendon_board"),
                               "--state-file", str(tmp_path / "tendon_board_state.json"), "--channels", "4")
    assert profiles.hil_setup(specs, tmp_path, channels=6)[0].argv[-2:] == ("--channels", "6")   # 3 modules
    assert not out[0].respawn
    assert profiles.hil_setup(specs, tmp_path, respawn_emulator=True)[0].respawn
    overlay = yaml.safe_load((tmp_path / "hil_params.yaml").read_text())
    assert overlay["tendon_driver"]["ros__parameters"]["serial_port"] == str(tmp_path / "tendon_board")
    assert overlay["arm_simulator"]["ros__parameters"]["tendon_source"] == "state"
    nodes = [s for s in out if s.name in profiles.ALL_NODES]
    assert {s.name for s in nodes} == set(profiles.PROFILES["hil"])
    for s in nodes:   # the overlay comes after the main file, so it wins
        assert s.argv[-4:] == ("--params-file", str(tmp_path / "params.yaml"), "--params-file",
                               str(tmp_path / "hil_params.yaml"))
    assert [s for s in out if s.name == profiles.GOAL_CHILD][0].argv == specs[-1].argv


def test_follow_takes_the_lengths_and_captures_interpolated_frames():
    sim = ArmSimulator(SimConfig(latency_s=(0.0, 0.0), camera_rate_hz=10.0))
    target = np.array([100.0, 120.0, 90.0, 90.0])
    sim.follow(target, [1.0, 2.0, 0.0, 0.0], 0.2)
    assert np.allclose(sim.tendon_lengths().ravel(), target) and sim.t == pytest.approx(0.2)
    assert np.allclose(sim.tendon_velocities().ravel(), [1.0, 2.0, 0.0, 0.0])
    frames = sim.poll_frames()
    assert [round(f.stamp, 3) for f in frames] == [0.0, 0.1, 0.2]
    # The frame at 0.1 s saw the arm half way: its end-effector marker lies between the others.
    ee = [np.array([f.ee.u, f.ee.v]) for f in frames]
    assert 0.3 < np.linalg.norm(ee[1] - ee[0]) / np.linalg.norm(ee[2] - ee[0]) < 0.7
    sim.follow([500.0, 10.0, 90.0, 90.0], [0, 0, 0, 0], 0.1)      # clipped to the geometry limits
    assert np.allclose(sim.tendon_lengths().ravel(), [200.0, 80.0, 90.0, 90.0])
    before = sim.tendon_lengths().copy()
    for bad in ([1.0, 2.0], [math.nan, 90, 90, 90]):
        with pytest.raises(InvalidInputError):
            sim.follow(bad, [0, 0, 0, 0], 0.1)
    assert np.array_equal(sim.tendon_lengths(), before)
