"""Per-call timing and a description of the machine the numbers come from."""

from __future__ import annotations

import importlib.metadata
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

WARMUP = 10


def time_calls(
    fn: Callable[..., Any], args: Sequence[tuple], keep: bool = False
) -> tuple[np.ndarray, list[Any]]:
    """Wall time [s] of ``fn(*a)`` for each ``a`` in ``args`` (after a short warm-up).

    Returns the times (len(args),) and, if ``keep``, each call's return value.
    """
    for a in args[:WARMUP]:
        fn(*a)
    clock = time.perf_counter
    times = np.empty(len(args))
    out: list[Any] = []
    for i, a in enumerate(args):
        t0 = clock()
        r = fn(*a)
        times[i] = clock() - t0
        if keep:
            out.append(r)
    return times, out


def summary_us(times: np.ndarray) -> dict[str, float]:
    """Median and 99th percentile [us]."""
    return {
        "median_us": float(1e6 * np.median(times)),
        "p99_us": float(1e6 * np.percentile(times, 99)),
    }


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def machine() -> dict[str, Any]:
    """CPU, cores, load, Python and the versions of the packages on the hot path."""
    from hocbf.core.compiled import find_compiler
    from hocbf.qp.daqp_direct import direct_library

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "load_average": [round(v, 2) for v in load],
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "casadi": _version("casadi"),
        "daqp": _version("daqp"),
        "numpy": _version("numpy"),
        "cvxpy": _version("cvxpy"),
        "quadprog": _version("quadprog"),
        "c_compiler": find_compiler() or "none (CasADi virtual machine)",
        "daqp_direct_call": direct_library() is not None,
    }
