"""Offline MPC evaluation: the LIP walker replacing an ETH/UCY pedestrian (paper Fig. 4b)."""
