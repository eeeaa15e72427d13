"""From observations to estimates: grasp planning, force estimation, contact."""
