<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>
    The tf2_msgs/TFMessage message of ROS 2 Jazzy (the /tf and /tf_static topics), built from its interface
    definition for the venv of the auvms package, where no tf2_msgs wheel exists. Only TFMessage: the services
    and actions of the real tf2_msgs are not needed here. Same definition, so the same type hash on the wire.
  </description>
  <maintainer email="auvms@example.org">auvms developers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
