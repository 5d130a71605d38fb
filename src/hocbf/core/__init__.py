"""Symbolic core: systems, input bounds, class-K functions and barrier functions."""
