"""Decisions: the grasp state machine, Ruckig motion, the pressure controller."""
