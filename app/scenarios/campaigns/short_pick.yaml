# The default pick cut at 2 s of sim time: a run does a whole start (a cell, the plan, the first of the loop) and
# costs seconds, so an engine's throughput is measured on real work (gripcell bench campaign).
name: short-pick
max_sim_time_s: 2.0
settle_after_s: 0.0
cell:
  gripper: origami3
  object: test-flat-20
grasp:
  force_limit_n: 4.0
