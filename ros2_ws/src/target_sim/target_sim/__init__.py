"""World simulator: simulation clock, lockstep stepping, targets and tracker plants."""
