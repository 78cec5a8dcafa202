"""The ROS 2 shell: one thin rclpy node per module here, each runnable as ``ros2 run origami_arm_vs
<name>`` (console scripts) or ``python -m origami_arm_vs.nodes.<name>``. All computing is in the
core modules one level up; these only declare parameters, convert messages and publish."""
