<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>nctf_bringup</name>
  <version>0.1.0</version>
  <description>
    Recording, replay and bringup of the NCTF ballscrew stage graph: a recorder node that
    writes rosbag2-compatible MCAP bags (ros2msg schemas, CDR payloads, metadata.yaml),
    a replay node that republishes a bag on sim time, and the plain-Python bag core
    (writer, reader with clear errors, per-experiment extraction) the analysis scripts use.
  </description>
  <maintainer email="maintainers@nctf-stage.dev">NCTF stage maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>nctf_msgs</depend>
  <depend>nctf_controller</depend>
  <exec_depend>nctf_common</exec_depend>
  <exec_depend>ballscrew_sim</exec_depend>
  <depend>rosgraph_msgs</depend>
  <depend>std_msgs</depend>
  <depend>builtin_interfaces</depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- foxglove_view: the pip package foxglove-sdk (scripts/requirements.txt) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
