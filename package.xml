<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>origami_arm_vs</name>
  <version>0.1.0</version>
  <description>
    Grow-to-shape control of a variable-length, tendon-driven continuum arm by adaptive
    image-based visual servoing: PCC arc fitting, image-space IK, growing references, an adaptive
    Jacobian servo, ArUco tracking, a serial tendon driver and a kinematic simulator.
  </description>
  <maintainer email="maintainers@users.noreply.origamiarmvs.example">origami_arm_vs maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <!-- The messages of the package's own topics (msg_defs/, built by colcon beside this package). -->
  <exec_depend>origami_arm_vs_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
