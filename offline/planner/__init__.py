"""Offline planner work: the CVAE model, training, export to TorchScript, evaluation, baselines."""
