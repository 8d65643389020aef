<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mlmpc_cli</name>
  <version>0.1.0</version>
  <description>The ML-MPC commands on PATH (mlmpc-campaign, mlmpc-replay, mlmpc-inspect-logs, mlmpc-estimate, the benchmarks): campaigns offline or through the graph, batch-log tools, benchmarks.</description>
  <maintainer email="mlmpc@example.org">ML-MPC team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>mlmpc_interfaces</exec_depend>
  <exec_depend>mlmpc_core</exec_depend>
  <exec_depend>mlmpc_ros</exec_depend>
  <exec_depend>mlmpc_bringup</exec_depend>
  <exec_depend>mlmpc_learner</exec_depend>
  <exec_depend>mlmpc_hmi</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
