"""The simulated quadrotor: rigid-body physics, wind, the ideal flavour's controller, the reference it tracks."""
