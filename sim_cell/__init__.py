"""The simulated grasping cell. Import `sim_cell.world.SimCell` for the PyBullet world;
`sim_cell.interface` holds the protocol the rest of GripCell talks to."""
