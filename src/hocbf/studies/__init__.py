"""Measurements of the paper's claims over many states (not single trajectories)."""
