<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>smart_ros</name>
  <version>0.1.0</version>
  <description>Shared ROS 2 plumbing of the SMART nodes: parameters declared from config dataclasses, the thread-to-executor service-call bridge.</description>
  <maintainer email="smart@example.com">SMART developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>smart_common</exec_depend>
  <exec_depend>smart_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
