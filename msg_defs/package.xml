<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>origami_arm_vs_msgs</name>
  <version>0.1.0</version>
  <description>
    The messages of origami_arm_vs's own topics (features, reference, desired shape, controller
    state, marker poses, module arcs, goal status, obstacles). Units and frames are in each field's
    comment: `ros2 interface show origami_arm_vs_msgs/msg/Features`.
  </description>
  <maintainer email="maintainers@users.noreply.origamiarmvs.example">origami_arm_vs maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
