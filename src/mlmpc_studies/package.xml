<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mlmpc_studies</name>
  <version>0.1.0</version>
  <description>Studies of ML-MPC campaigns: a study file expanded into cells, run as Dask tasks, results in one Parquet store read with DuckDB; report figures; Optuna tuning. No ROS import.</description>
  <maintainer email="mlmpc@example.org">ML-MPC team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>mlmpc_core</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
