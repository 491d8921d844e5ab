# The FetchIt! arena (ICRA 2019) as a scenario: the layout is data, read into the typed
# dataclasses of drake_arena/scenario.py (a typo is an error at load). Metres, kilograms,
# seconds, radians; the arena's centre is the origin, z up.
arena:
  size: 3.05
  wall_height: 0.6
  wall_thickness: 0.05
time_step: 0.01
robot:
  base_radius: 0.2795
  base_height: 0.36
  base_mass: 70.0
  nav_speed: 0.35
  nav_accel: 0.35
  turn_speed: 1.5
  turn_accel: 0.8
  torso_travel: 0.386
  torso_speed: 0.1
  shoulder_height: 0.726
  upper_arm: 0.352
  forearm: 0.321
  wrist: 0.137
  arm_joint_speed: 1.25
  finger_travel: 0.05
  finger_speed: 0.05
  finger_force: 60.0
  start: {x: -0.4, y: -0.45, yaw: -1.5708}
  # The tray the caddy rides on (load-caddy, place-onboard, deliver-onboard): low, ahead of
  # the base and beside it (the pocket clears the base's side), under the tabletops at a
  # station, where the arm reaches into every slot of the caddy with a part held level in
  # its usual posture (nearer in or higher, it would have to turn its upper arm over).
  tray: {x: 0.48, y: 0.0, z: 0.10, yaw: 1.5708, pocket: 0.285, lip: 0.012, thickness: 0.02}
tables:
  # Six tables around the perimeter leave about 2 m x 2 m to drive in.
  - {name: caddy_table, x: -0.4, y: -1.245, yaw: 0.0, length: 0.92, width: 0.46, height: 0.785}
  - {name: inspection_table, x: 0.6, y: -1.245, yaw: 0.0, length: 0.92, width: 0.46, height: 0.785}
  - {name: screw_table, x: -1.245, y: 0.0, yaw: 1.5708, length: 0.92, width: 0.46, height: 0.785}
  - {name: smallgear_table, x: -0.5, y: 1.245, yaw: 0.0, length: 0.92, width: 0.46, height: 0.785}
  - {name: largegear_table, x: 0.5, y: 1.245, yaw: 0.0, length: 0.92, width: 0.46, height: 0.785}
  - {name: gearbox_table, x: 1.245, y: 0.2, yaw: 1.5708, length: 0.92, width: 0.46, height: 0.785}
stations:
  # Where the robot stands for each location of the domain: facing its table, 0.8 m from
  # the table's centre line, where the arm reaches the whole width of a part (the near end
  # of a gearbox part too: closer in, the Fetch-like arm would have to fold past its elbow's
  # limit).
  - {name: caddy, table: caddy_table, x: -0.4, y: -0.45, yaw: -1.5708}
  - {name: inspection, table: inspection_table, x: 0.6, y: -0.45, yaw: -1.5708}
  - {name: screw1, table: screw_table, x: -0.45, y: 0.0, yaw: 3.1416}
  - {name: screw2, table: screw_table, x: -0.45, y: 0.0, yaw: 3.1416}
  - {name: smallgear, table: smallgear_table, x: -0.5, y: 0.45, yaw: 1.5708}
  - {name: largegear, table: largegear_table, x: 0.5, y: 0.45, yaw: 1.5708}
  - {name: gearboxtop, table: gearbox_table, x: 0.45, y: 0.2, yaw: 0.0}
  - {name: gearboxbottom, table: gearbox_table, x: 0.45, y: 0.2, yaw: 0.0}
parts:
  # Extents and masses of the official simulation's models; where each lies on its table
  # (offsets in the table's frame, along its length and across it; yaw, the heading in the
  # table's frame: the gearbox parts point at the robot so the fingers close across them) and
  # how far a run randomises that; slot: where it goes in the caddy (x, y in the caddy's
  # frame, whose +y faces the robot at the caddy station, and height above the caddy floor):
  # the gears and screws in the row nearest the robot, the gearbox parts lengthwise in the
  # side compartments, every slot clear of the handle post for the hand that lowers it.
  - {name: screw1, shape: cylinder, size: [0.030, 0.030, 0.061], mass: 0.059, table: screw_table, along: -0.08, across: 0.0, jitter: 0.02, slot: [0.030, 0.075, 0.0]}
  - {name: screw2, shape: cylinder, size: [0.030, 0.030, 0.061], mass: 0.059, table: screw_table, along: 0.08, across: 0.0, jitter: 0.02, slot: [0.075, 0.075, 0.0]}
  - {name: smallgear, shape: cylinder, size: [0.034, 0.034, 0.044], mass: 0.057, table: smallgear_table, along: 0.0, across: 0.0, jitter: 0.02, slot: [-0.078, 0.075, 0.0]}
  - {name: largegear, shape: cylinder, size: [0.064, 0.064, 0.115], mass: 0.238, table: largegear_table, along: 0.0, across: 0.0, jitter: 0.02, slot: [-0.025, 0.075, 0.0]}
  - {name: gearboxtop, shape: box, size: [0.170, 0.056, 0.032], mass: 0.228, table: gearbox_table, along: -0.15, across: 0.0, yaw: 1.5708, jitter: 0.015, slot: [0.080, -0.027, 0.0]}
  - {name: gearboxbottom, shape: box, size: [0.170, 0.039, 0.052], mass: 0.371, table: gearbox_table, along: 0.15, across: 0.0, yaw: 1.5708, jitter: 0.015, slot: [-0.080, -0.027, 0.0]}
caddy:
  name: caddy
  table: caddy_table
  size: [0.235, 0.235, 0.128]
  wall: 0.006
  mass: 0.6
  handle_height: 0.08
  # set down by hand: within 1 cm and 0.05 rad of its place on the map, which the robot
  # perceives before it places into the caddy or delivers it
  jitter: 0.01
  yaw_jitter: 0.05
sensing:
  # Errors of the robot's perception (a head RGB-D camera at about 1 m) and localisation
  # (a laser localiser on a mapped floor), as standard deviations; and the mean times of a
  # perception and of planning one motion, gamma-distributed with shape time_shape
  # (docs/guides/arena.md).
  perception_xy: 0.01
  perception_z: 0.005
  # the caddy, a 23 cm box fitted to the depth image, more closely than a 3 cm part
  perception_caddy_xy: 0.005
  perception_yaw: 0.02
  fov: 1.2
  range: 1.3
  localization_xy: 0.02
  localization_yaw: 0.025
  perception_time: 2.0
  planning_time: 0.8
  time_shape: 3.0
