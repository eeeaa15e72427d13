"""The grasp-rectangle planner of seed 001: features, ranking SVM, search, gripper choice."""
