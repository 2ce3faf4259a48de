<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>target_sim</name>
  <version>0.1.0</version>
  <description>World simulator: simulation clock, lockstep stepping, targets and tracker plants.</description>
  <maintainer email="dev@example.com">Ellipsoid Graphs Team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ellipsoid_map</exec_depend>
  <exec_depend>monitoring_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
