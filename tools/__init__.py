"""Tools people run and that end: the demo, evaluation sweeps, the soak, fault injection, latency
analysis, the launcher. Long-lived processes are in services/."""
