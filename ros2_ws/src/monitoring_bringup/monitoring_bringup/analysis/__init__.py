"""Offline analysis of recorded runs: scoring, reports, figures and animation."""
