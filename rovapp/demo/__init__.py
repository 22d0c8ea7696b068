"""``rovapp demo``: the paper's tank experiment, simulator and app in lockstep, evaluated."""
