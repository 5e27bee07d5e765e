<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lmg_monitor</name>
  <version>0.1.0</version>
  <description>
    Example downstream package of los_mpc_guidance: a cross-track error monitor that raises an
    alarm when the vessel leaves its path after it has settled, with tests that use the
    los_mpc_guidance testing API and pytest plugin (live lockstep stack, replay, golden run).
  </description>
  <maintainer email="maintainers@los-mpc-guidance.invalid">los_mpc_guidance maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>los_mpc_guidance</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
