<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>monitoring_bringup</name>
  <version>0.1.0</version>
  <description>Launcher, recorder, replay, scorer and figures for whole-system runs.</description>
  <maintainer email="dev@example.com">Ellipsoid Graphs Team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>coordinator</exec_depend>
  <exec_depend>ellipsoid_map</exec_depend>
  <exec_depend>map_publisher</exec_depend>
  <exec_depend>monitoring_common</exec_depend>
  <exec_depend>target_sim</exec_depend>
  <exec_depend>tracker_mpc</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
