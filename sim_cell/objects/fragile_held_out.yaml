# The held-out fragile suite: never collected, trained or tuned on (its own file, its own category). New sizes,
# masses, aspect ratios and colours of the four shapes, to judge the force-limited grip on objects a model has
# not seen (`gripcell bench fragile --suite held-out`). Same fields as fragile.yaml; every object at least
# 4.4 cm tall for the same reason.
objects:
  - name: muffin
    shape: cylinder
    size: [0.026, 0.05]
    mass_kg: 0.04
    friction: 1.4
    break_force_n: 2.5
    rgba: [0.45, 0.28, 0.15, 1]
  - name: peach
    shape: sphere
    size: [0.027]
    mass_kg: 0.07
    friction: 1.6
    break_force_n: 2.5
    rgba: [0.98, 0.62, 0.42, 1]
  - name: vial
    shape: cylinder
    size: [0.012, 0.075]
    mass_kg: 0.02
    friction: 0.7
    break_force_n: 1.5
    rgba: [0.55, 0.75, 0.95, 1]
  - name: kiwi
    shape: sphere
    size: [0.024]
    mass_kg: 0.07
    friction: 1.8
    break_force_n: 1.5
    rgba: [0.42, 0.33, 0.18, 1]
  - name: pastry-box
    shape: box
    size: [0.02, 0.014, 0.024]
    mass_kg: 0.025
    friction: 1.3
    break_force_n: 1.0
    rgba: [0.82, 0.7, 0.5, 1]
  - name: plastic-cup
    shape: cup
    size: [0.03, 0.08]
    mass_kg: 0.012
    friction: 1.2
    break_force_n: 0.9
    rgba: [0.6, 0.85, 0.7, 1]
  - name: ornament
    shape: sphere
    size: [0.028]
    mass_kg: 0.02
    friction: 1.5
    break_force_n: 0.8
    rgba: [0.75, 0.1, 0.5, 1]
  - name: meringue
    shape: sphere
    size: [0.022]
    mass_kg: 0.006
    friction: 1.2
    break_force_n: 0.4
    rgba: [0.99, 0.97, 0.9, 1]
  - name: eclair
    shape: box
    size: [0.014, 0.022, 0.023]
    mass_kg: 0.01
    friction: 1.3
    break_force_n: 0.35
    rgba: [0.55, 0.35, 0.2, 1]
