<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>nctf_common</name>
  <version>0.1.0</version>
  <description>
    What the simulator and the controller must agree on, written once: the per-sample
    messages packed to and read from CDR by hand (stage/state, stage/truth,
    stage/current_command, controller/state), the QoS of the control loop and of the
    recorded streams, and the nodes' main() with a clean stop on SIGINT/SIGTERM.
  </description>
  <maintainer email="maintainers@nctf-stage.dev">NCTF stage maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>nctf_msgs</depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
