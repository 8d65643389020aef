<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mlmpc_opcua</name>
  <version>0.1.0</version>
  <description>The plant behind OPC UA: a plant server (asyncua) and the gateway node.</description>
  <maintainer email="mlmpc@example.org">ML-MPC team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>mlmpc_interfaces</exec_depend>
  <exec_depend>mlmpc_core</exec_depend>
  <exec_depend>mlmpc_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
