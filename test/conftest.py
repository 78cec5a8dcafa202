"""Shared test settings: hypothesis profiles (CI runs the same number of examples as a laptop)."""
import os

from hypothesis import HealthCheck, settings

settings.register_profile("default", max_examples=200, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("ci", max_examples=200, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("ci" if os.environ.get("CI") else "default")

# Every ROS test runs on one machine: Fast DDS gets the package's loopback profile (shared-memory
# segments large enough for camera images, UDP on 127.0.0.1 only), as the launcher gives the sim
# profile. Set before any test creates a participant; subprocesses inherit it.
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE",
                      os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                   "config", "fastdds_localhost.xml"))

# The in-process observers (rosgraph.Observer, colcon's probe) are ROS participants too: like every
# child process (rosgraph.ros_env) they discover on loopback only, however pytest was started.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
