"""Collocation MPC with switching ellipsoid constraints and one controller node per tracker."""
