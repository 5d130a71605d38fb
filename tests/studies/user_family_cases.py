"""The unicycle family of examples/ (imported from there) and a tiny spec of it."""

import os
import sys
from pathlib import Path

import hocbf

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
if str(EXAMPLES) not in sys.path:
    sys.path.insert(0, str(EXAMPLES))

UNICYCLE = {
    "name": "unicycle_tiny",
    "family": "unicycle",
    "seed": 5,
    "n_rollouts": 10,
    "methods": "all",
    "parameters": {
        "duration": 1.0,
        "py0": {"distribution": "uniform", "low": -0.4, "high": 0.4},
        "v0": {"distribution": "uniform", "low": 0.5, "high": 1.5},
    },
}


def cli_env() -> dict:
    """An environment whose python finds this hocbf and the example's plugin module."""
    src = str(Path(hocbf.__file__).resolve().parents[1])
    path = os.pathsep.join(p for p in (src, str(EXAMPLES), os.environ.get("PYTHONPATH")) if p)
    return dict(os.environ, PYTHONPATH=path, MPLBACKEND="Agg")
