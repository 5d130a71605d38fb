"""Closed-loop simulation and its frozen result."""
