"""los_mpc_guidance: MPC-based optimal LOS path following for underactuated vessels.

Implements A. Pavlov, H. Nordahl, M. Breivik, "MPC-based optimal path following for
underactuated vessels", IFAC MCMC 2009, as a ROS 2 Jazzy package.

Layout:
    los_mpc_guidance.core   the guidance algorithms; imports neither rclpy nor any message package
    los_mpc_guidance.nodes  thin rclpy nodes (vessel_plant, autopilot, mpc_planner, mcap_recorder)
    los_mpc_guidance.bag    rosbag2/MCAP reading, writing and recovery (rosbags, mcap)
    los_mpc_guidance.tools  command-line tools for people (paper experiment, benchmark, bag tools)
"""

__version__ = '0.1.0'
