# A lawn-mower survey for the model ship (u_d = 0.2 m/s): three 100-m transects along odom +x,
# 8 m apart, joined by 8-m cross legs (90-degree corners; each transect runs opposite to the
# one before: a 180-degree change of course through two corners), and a last leg that turns
# straight back along the last transect (a 180-degree hairpin at one waypoint). 6 legs, 416 m,
# about 35 min at u_d.
#
# The transects are long enough for integral LOS to remove a cross current's offset on each
# (below 1 cm takes it about 250-400 s, 50-80 m at u_d, from a leg switch or from the start 4 m
# off; README "Route study"). They were 24 m before 2026-12-17: too short for that.
#
# A ROS parameter overlay (odom frame, ENU, m): give it to the stack after config/guidance.yaml
# (--params-file), or to the headless runner: los_mpc_paper --route config/routes/survey.yaml.
# Every leg must be longer than switch_distance (core/route.py checks it).
/**:
  ros__parameters:
    route:
      waypoints: [0.0, 0.0,  100.0, 0.0,   # transect 1, east
                  100.0, 8.0,              # cross leg, north (90 deg to port)
                  0.0, 8.0,                # transect 2, west
                  0.0, 16.0,               # cross leg, north (90 deg to starboard)
                  100.0, 16.0,             # transect 3, east
                  0.0, 16.0]               # hairpin: back west along transect 3 (180 deg)
      switch_distance: 3.0     # m: the next leg when the along-track distance to the leg's end is below it
      end_of_route: hold_course  # or stop (zero thrust at the last waypoint)
