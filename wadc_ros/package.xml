<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>wadc_ros</name>
  <version>0.1.0</version>
  <description>
    Node graph of the wide-area damping control toolchain: grid_sim_node (power-system simulation),
    pmu_node (PMUs and PDC with channel emulation) and controller_node (wide-area damping
    controller), with MCAP recording and replay.
  </description>
  <maintainer email="wadc@example.org">wadc developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>wadc_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
