<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ballscrew_sim</name>
  <version>0.1.0</version>
  <description>
    Emulated ultra-precision ballscrew servo stage (Maeda and Sato, Precision Engineering
    2008, Fig. 2b and Table 1): physics core (two-inertia screw/nut model, friction,
    amplifier, laser and encoder) and a ROS 2 node that owns sim time and publishes the
    stage state each sample.
  </description>
  <maintainer email="maintainers@nctf-stage.dev">NCTF stage maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>nctf_msgs</depend>
  <depend>nctf_common</depend>
  <depend>rosgraph_msgs</depend>
  <depend>std_msgs</depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
