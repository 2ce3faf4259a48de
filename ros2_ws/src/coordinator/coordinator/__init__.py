"""Target assignment, visit detection and staleness-ordered visiting."""
