"""ETH/UCY crowd data: parsing and windowing for the planner, and the substitution of a pedestrian
by the robot (used by the sim's crowd replay, planner training and the evaluations). The data
itself is not in the repository: pass its root with --data / --dataset or $ETH_UCY."""
