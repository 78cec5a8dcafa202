"""ament_python build of origami_arm_vs (colcon on a ROS install, or `pip install -e .` in a venv)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "origami_arm_vs"
# The `ros2 run origami_arm_vs <node>` executables; each is origami_arm_vs/nodes/<node>.py.
NODES = ("arm_simulator", "arc_fitter", "reference_generator", "servo_controller", "marker_tracker",
         "camera_capture", "tendon_driver", "reference_tool")

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # The reference tool's page (served by the node; no CDN).
    package_data={f"{PACKAGE}.tool": ["web/*.html", "web/*.js", "web/*.css"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="origami_arm_vs maintainers",
    maintainer_email="maintainers@users.noreply.origamiarmvs.example",
    description="Grow-to-shape adaptive visual servoing of a variable-length continuum arm",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            f"origami_arm_vs_scenario = {PACKAGE}.evaluation.scenario_cli:main",
            f"origami_arm_vs_launch = {PACKAGE}.runtime.launch:main",
            f"origami_arm_vs_emulator = {PACKAGE}.driver.emulator:main",
            f"origami_arm_vs_record_plot = {PACKAGE}.evaluation.record_plot:main",
        ] + [f"{node} = {PACKAGE}.nodes.{node}:main" for node in NODES],
    },
)
