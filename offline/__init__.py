"""Offline work: training and evaluating the planner, the LIP-in-ETH/UCY evaluation, their results."""
