# Deformable materials for the poke station and the grippers (sim_cell/deformable.py: columns on springs).
# The seed's materials in kind: a sponge (soft, a broad dent), a PET-bottle-like shell (stiff, gives as a whole,
# little to see), a soft tissue pad (viscous, the arm's place) and a rubber tube (the seed's section 4.3).
# Fields: surface (block, shell, pad, tube), size_m [x, y, height of the top above the base], columns [x, y],
# stiffness_n_m (each column to its rest), coupling_n_m (to its neighbours along x), coupling_y_ratio (along y,
# as a share), friction_n (each column's Coulomb friction: the hysteresis), damping_n_s_m, travel_m (deepest),
# rgba, stripe_rgba (every other row: the texture that shows the dent), force_limit_n.
# grip: the same material as an object the grippers squeeze and lift (soft-NAME in the object registry; the poke
# station never reads it): a rigid core with a grid of columns on each face normal to x, sliding along x. Its own
# values at that size: size_m [x with the columns, y, z], columns [across (y), rows (z)] per face, column_length_m
# (out of the core), stiffness_n_m, coupling_n_m (to the neighbour across), coupling_z_ratio (to the next row, as a
# share), friction_n, damping_n_s_m, travel_m (the slide's limit: the face bottoms out), core_mass_kg (the columns'
# mass is added: the least their springs are stable with at the cell's physics step), force_limit_n (the object's:
# about where a finger's row bottoms out, crushed; past it the dent stops growing and no camera can tell more).
materials:
  - name: sponge
    surface: block
    size_m: [0.08, 0.08, 0.04]
    columns: [9, 9]
    stiffness_n_m: 8.0
    coupling_n_m: 20.0
    coupling_y_ratio: 1.0
    friction_n: 0.006
    damping_n_s_m: 0.3
    travel_m: 0.025
    rgba: [0.95, 0.82, 0.25, 1]
    stripe_rgba: [0.80, 0.62, 0.12, 1]
    force_limit_n: 6.0
    grip:
      size_m: [0.056, 0.045, 0.05]
      columns: [2, 4]
      column_length_m: 0.016
      stiffness_n_m: 50.0
      coupling_n_m: 10.0
      coupling_z_ratio: 4.0
      friction_n: 0.01
      damping_n_s_m: 0.05
      travel_m: 0.013
      core_mass_kg: 0.01
      force_limit_n: 3.0
  - name: bottle
    surface: shell
    size_m: [0.08, 0.10, 0.05]
    columns: [9, 11]
    stiffness_n_m: 25.0
    coupling_n_m: 120.0
    coupling_y_ratio: 1.0
    friction_n: 0.01
    damping_n_s_m: 0.5
    travel_m: 0.012
    rgba: [0.72, 0.85, 0.92, 1]
    stripe_rgba: [0.62, 0.78, 0.88, 1]
    force_limit_n: 8.0
    grip:
      size_m: [0.056, 0.045, 0.05]
      columns: [2, 4]
      column_length_m: 0.012
      stiffness_n_m: 90.0
      coupling_n_m: 10.0
      coupling_z_ratio: 4.0
      friction_n: 0.015
      damping_n_s_m: 0.03
      travel_m: 0.009
      core_mass_kg: 0.01
      force_limit_n: 3.5
  - name: tissue
    surface: pad
    size_m: [0.08, 0.10, 0.03]
    columns: [9, 11]
    stiffness_n_m: 12.0
    coupling_n_m: 12.0
    coupling_y_ratio: 1.0
    friction_n: 0.008
    damping_n_s_m: 1.0
    travel_m: 0.02
    rgba: [0.91, 0.72, 0.60, 1]
    stripe_rgba: [0.86, 0.66, 0.55, 1]
    force_limit_n: 4.0
    grip:
      size_m: [0.056, 0.045, 0.05]
      columns: [2, 4]
      column_length_m: 0.014
      stiffness_n_m: 60.0
      coupling_n_m: 8.0
      coupling_z_ratio: 4.0
      friction_n: 0.01
      damping_n_s_m: 0.1
      travel_m: 0.011
      core_mass_kg: 0.01
      force_limit_n: 2.5
  - name: tube
    surface: tube
    size_m: [0.03, 0.12, 0.03]
    columns: [5, 13]
    stiffness_n_m: 40.0
    coupling_n_m: 20.0
    coupling_y_ratio: 4.0
    friction_n: 0.01
    damping_n_s_m: 0.3
    travel_m: 0.012
    rgba: [0.55, 0.12, 0.10, 1]
    stripe_rgba: [0.78, 0.45, 0.30, 1]
    force_limit_n: 6.0
    grip:
      size_m: [0.056, 0.045, 0.05]
      columns: [2, 4]
      column_length_m: 0.013
      stiffness_n_m: 80.0
      coupling_n_m: 10.0
      coupling_z_ratio: 3.0
      friction_n: 0.01
      damping_n_s_m: 0.05
      travel_m: 0.01
      core_mass_kg: 0.01
      force_limit_n: 3.0
