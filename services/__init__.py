"""Long-lived processes, one package each (router, sim, wbc, mpc, planner, recorder, replay, viz, goal)."""
