# A top-down pick and place planned on the overhead image: the cell's L-shaped evaluation part, whose arms
# are longer than the jamming bed; the planner scores every gripper and takes the most confident one. No force
# limit is given, so every gripper is a candidate (the jamming bed cannot regulate its squeeze).
# Any object: gripcell run pick-top --object random_urdfs/512/512.urdf [--gripper jamming|parallel|origami3]
name: pick-top
force_source: origripnet  # the origami's, if chosen; the jaws and the bed read their own sensors
max_sim_time_s: 60.0  # three grasps of the bed (its press slows once it meets the object: 12 s a grasp) and a carry
place_tolerance_m: 0.03
cell:
  gripper: auto
  object: shape-L-eval
  object_xy_m: [0.55, 0.0]
  background: white
  seed: 0
grasp:
  place_xy_m: [0.55, 0.22]
  target_force_n: 5.0  # the origami's
  grip:
    jaws:
      target_force_n: 20.0  # no limit given: the jaws hold firmly (their drive gives 25 N at most)
  force_limit_n: .inf  # none given: every gripper is a candidate, the bed's squeeze included
