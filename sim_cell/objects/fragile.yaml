# The fragile suite, easy to hard: each object breaks when the true grip force exceeds break_force_n.
# Every object stands at least 4.4 cm tall: the fingertips grip at or below its middle from the
# lowest TCP height (2 cm), so a sphere is not squeezed out downwards.
# Hard means a low limit and a high weight for it: the grip must hold the weight with little force.
# Fields: shape (sphere, box, cylinder standing on its end, cup), size (m: sphere [radius],
# box [half x, half y, half z], cylinder [radius, length], cup [radius, height]), mass_kg,
# friction (lateral; PyBullet multiplies it with the finger pads' 2.5), break_force_n (N), rgba.
objects:
  - name: sponge
    shape: box
    size: [0.016, 0.016, 0.025]
    mass_kg: 0.015
    friction: 1.5
    break_force_n: 5.0
    rgba: [0.95, 0.85, 0.25, 1]
  - name: egg
    shape: sphere
    size: [0.023]
    mass_kg: 0.055
    friction: 1.2
    break_force_n: 4.0
    rgba: [0.93, 0.88, 0.78, 1]
  - name: bulb
    shape: cylinder
    size: [0.018, 0.07]
    mass_kg: 0.03
    friction: 0.8
    break_force_n: 3.0
    rgba: [0.85, 0.95, 1.0, 1]
  - name: tomato
    shape: sphere
    size: [0.025]
    mass_kg: 0.06
    friction: 2.0
    break_force_n: 2.0
    rgba: [0.85, 0.15, 0.1, 1]
  - name: paper-cup
    shape: cup
    size: [0.028, 0.07]
    mass_kg: 0.01
    friction: 1.5
    break_force_n: 1.2
    rgba: [0.98, 0.98, 0.92, 1]
  - name: tofu
    shape: box
    size: [0.016, 0.016, 0.025]
    mass_kg: 0.03
    friction: 1.5
    break_force_n: 1.0
    rgba: [0.97, 0.96, 0.88, 1]
  - name: strawberry
    shape: sphere
    size: [0.023]
    mass_kg: 0.02
    friction: 2.0
    break_force_n: 0.8
    rgba: [0.8, 0.05, 0.2, 1]
  - name: wafer
    shape: box
    size: [0.012, 0.02, 0.025]
    mass_kg: 0.004
    friction: 1.0
    break_force_n: 0.5
    rgba: [0.95, 0.75, 0.3, 1]
  - name: cream-puff
    shape: sphere
    size: [0.023]
    mass_kg: 0.008
    friction: 1.5
    break_force_n: 0.3
    rgba: [0.9, 0.75, 0.45, 1]
