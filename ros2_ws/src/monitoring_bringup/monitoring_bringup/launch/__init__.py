"""Launching a run: the launcher, its child processes, preflight checks and run parameters."""
