<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>los_mpc_guidance</name>
  <version>0.1.0</version>
  <description>
    MPC-based optimal path following for underactuated surface vessels (Pavlov, Nordahl and
    Breivik, 2009): line-of-sight guidance whose lookahead distance Delta is steered by a
    model predictive controller inside the paper's stability constraints, a feedback-linearising
    autopilot, a simulated Cybership II plant, an MCAP recorder and bag tools.
  </description>
  <maintainer email="maintainers@los-mpc-guidance.invalid">los_mpc_guidance maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-psutil</exec_depend>
  <!-- casadi, osqp, mcap, mcap-ros2-support, rosbags and zstandard have no rosdep key we could
       confirm; declaring an unknown key would break `rosdep install`. They are installed with
       pip from requirements-ros.txt (README, "On a real ROS 2 Jazzy install"). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
