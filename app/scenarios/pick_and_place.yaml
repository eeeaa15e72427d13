# The default scenario: pick the seed's test object (Flat end, 20 mm module) with the
# 3-joint origami gripper and place it 22 cm to the side, the grip closed on OriGripNet's estimate from the
# wrist camera (the load cell only judges; --force-source oracle closes it on the load cell, a baseline).
name: pick-and-place
force_source: origripnet
max_sim_time_s: 40.0
place_tolerance_m: 0.03
cell:
  gripper: origami3
  object: test-flat-20
  object_xy_m: [0.55, 0.0]
  background: white
  seed: 0
grasp:
  place_xy_m: [0.55, 0.22]
  target_force_n: 2.5
  force_limit_n: 4.0
