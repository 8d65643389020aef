<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mlmpc_core</name>
  <version>0.1.0</version>
  <description>Numerical core of ML-MPC for batch processes: plant models, the ML-MPC QP (OSQP), estimators, the batch loop. No ROS import.</description>
  <maintainer email="mlmpc@example.org">ML-MPC team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
