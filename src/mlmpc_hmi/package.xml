<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mlmpc_hmi</name>
  <version>0.1.0</version>
  <description>Operator screen: a read-only web page on localhost fed by the graph's topics (live trend, progress, error_norm per batch, model, diagnostics and alarms, finished batches from their MCAP).</description>
  <maintainer email="mlmpc@example.org">ML-MPC team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>mlmpc_interfaces</exec_depend>
  <exec_depend>mlmpc_core</exec_depend>
  <exec_depend>mlmpc_ros</exec_depend>
  <exec_depend>mlmpc_learner</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
