"""Launcher, recorder, replay, scorer and figures for whole-system runs."""
