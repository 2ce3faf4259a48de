<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ellipsoid_map</name>
  <version>0.1.0</version>
  <description>Free-space ellipsoid decomposition, ellipsoid graph, planning, map loading, viewing cone and unicycle model.</description>
  <maintainer email="dev@example.com">Ellipsoid Graphs Team</maintainer>
  <license>Apache-2.0</license>
  <!-- casadi only for unicycle_rhs on casadi symbols (the MPC's collocation); imported lazily -->
  <exec_depend>python3-casadi-pip</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
