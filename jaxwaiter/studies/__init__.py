"""Studies on top of the solver: parameter sweeps, sensitivities, tray-layout design."""
