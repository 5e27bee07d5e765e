# A zig-zag for the model ship (u_d = 0.2 m/s): five legs of 22.4 m alternating +-26.6 deg about
# odom +x (turns of 53 deg to either side), 112 m, about 9.5 min at u_d.
#
# A ROS parameter overlay (odom frame, ENU, m): give it to the stack after config/guidance.yaml
# (--params-file), or to the headless runner: los_mpc_paper --route config/routes/zigzag.yaml.
/**:
  ros__parameters:
    route:
      waypoints: [0.0, 0.0,  20.0, 10.0,  40.0, 0.0,  60.0, 10.0,  80.0, 0.0,  100.0, 10.0]
      switch_distance: 3.0     # m
      end_of_route: hold_course
