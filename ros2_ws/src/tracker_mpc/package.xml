<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tracker_mpc</name>
  <version>0.1.0</version>
  <description>Collocation MPC with switching ellipsoid constraints and one controller node per tracker.</description>
  <maintainer email="dev@example.com">Ellipsoid Graphs Team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ellipsoid_map</exec_depend>
  <exec_depend>monitoring_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <!-- casadi (IPOPT, FATROP) comes from PyPI (requirements.lock); a C compiler is optional (compiled NLP functions) -->
  <exec_depend>python3-casadi-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
