"""The grasp planner in the cell: label collection, training, evaluation, calibration and the probes."""
