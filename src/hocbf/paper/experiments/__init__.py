"""Measurements behind docs/findings.md, each run as ``python -m hocbf.paper.experiments.NAME``."""
