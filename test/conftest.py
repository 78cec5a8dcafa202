"""Shared test settings: one hypothesis profile for every machine, Fast DDS on loopback."""
import os

from hypothesis import HealthCheck, settings

# One profile, the same on a laptop and on CI: a property test that passed only under CI's
# derandomized examples once hid a real tolerance bug locally. Derandomized, so a run is
# repeatable and a failure reproduces on any machine; widen the search on purpose with
# HYPOTHESIS_PROFILE=explore (2000 random examples per test).
settings.register_profile("origami", max_examples=200, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("explore", max_examples=2000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "origami"))

# Every ROS test runs on one machine: Fast DDS gets the package's loopback profile (shared-memory
# segments large enough for camera images, UDP on 127.0.0.1 only), as the launcher gives the sim
# profile. Set before any test creates a participant; subprocesses inherit it.
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE",
                      os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                   "config", "fastdds_localhost.xml"))

# The in-process observers (rosgraph.Observer, colcon's probe) are ROS participants too: like every
# child process (rosgraph.ros_env) they discover on loopback only, however pytest was started.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
