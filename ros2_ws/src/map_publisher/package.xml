<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>map_publisher</name>
  <version>0.1.0</version>
  <description>The map node: decompose a map file and publish obstacles, ellipsoids and graph, latched.</description>
  <maintainer email="dev@example.com">Ellipsoid Graphs Team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ellipsoid_map</exec_depend>
  <exec_depend>monitoring_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
