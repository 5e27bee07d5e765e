# A lawn-mower survey for the model ship (u_d = 0.2 m/s): four 24-m transects along odom +x,
# 8 m apart, joined by 8-m cross legs (90-degree corners; each transect runs opposite to the
# one before: a 180-degree change of course through two corners), and a last leg that turns
# straight back along the last transect (a 180-degree hairpin at one waypoint). 8 legs, 144 m,
# about 12 min at u_d.
#
# A ROS parameter overlay (odom frame, ENU, m): give it to the stack after config/guidance.yaml
# (--params-file), or to the headless runner: los_mpc_paper --route config/routes/survey.yaml.
# Every leg must be longer than switch_distance (core/route.py checks it).
/**:
  ros__parameters:
    route:
      waypoints: [0.0, 0.0,  24.0, 0.0,    # transect 1, east
                  24.0, 8.0,               # cross leg, north (90 deg to port)
                  0.0, 8.0,                # transect 2, west
                  0.0, 16.0,               # cross leg, north (90 deg to starboard)
                  24.0, 16.0,              # transect 3, east
                  24.0, 24.0,              # cross leg, north
                  0.0, 24.0,               # transect 4, west
                  24.0, 24.0]              # hairpin: back east along transect 4 (180 deg)
      switch_distance: 3.0     # m: the next leg when the along-track distance to the leg's end is below it
      end_of_route: hold_course  # or stop (zero thrust at the last waypoint)
