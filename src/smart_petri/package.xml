<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>smart_petri</name>
  <version>0.1.0</version>
  <description>The Petri-net engine (no ROS): P/T nets, WF-nets, PNML, reachability, coverability, soundness, and the smart-petri CLI.</description>
  <maintainer email="smart@example.com">SMART developers</maintainer>
  <license>Apache-2.0</license>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
