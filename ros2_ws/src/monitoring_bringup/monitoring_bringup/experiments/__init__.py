"""Batch experiments: the paper's matrix of runs (maps x methods x seeds), run, resumed, reported."""
