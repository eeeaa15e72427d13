# Force-limited gripping of a fragile object: the tomato from the fragile suite (sim_cell/objects/fragile.yaml)
# with the 3-joint origami gripper. The grip regulates to half the object's break force; a slip raises it
# towards 90 % of it. Any URDF can be made fragile: gripcell run fragile --object PATH --break-force N [--mass KG]
name: fragile
force_source: origripnet
max_sim_time_s: 45.0
place_tolerance_m: 0.03
cell:
  gripper: origami3
  object: tomato
  object_xy_m: [0.55, 0.0]
  background: white
  seed: 0
grasp:
  place_xy_m: [0.55, 0.22]
  target_force_n: 5.0
  target_fraction_of_limit: 0.5
  force_limit_n: 10.0
