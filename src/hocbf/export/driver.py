"""Build an export and run its driver: the language-neutral check of an export.

The driver reads raw little-endian float64 rows [t, x (n), u_nom (q), params (n_p)] and
writes rows [u (q), status]; with ``--repeat K`` it times every step and prints
``median_ns M p99_ns P`` on its last line.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hocbf.errors import DimensionError, HocbfError
from hocbf.export.writer import Export

_TIMING = re.compile(r"median_ns (\d+) p99_ns (\d+)\s*$")


class BuildError(HocbfError, RuntimeError):
    """``make`` or the driver failed; the message carries their output."""


@dataclass(frozen=True)
class DriverResult:
    """What the driver wrote: u (rows, q), status (rows,) int; timings with --repeat;
    with ``diag=True`` per row: diag (rows, d), active (rows, k) bool, qp_status
    (-1: no QP), daqp_exitflag, residual and least_violation (NaN where not computed),
    post (rows, d_post) from the post Function (empty without one)."""

    u: np.ndarray
    status: np.ndarray
    median_ns: int | None = None
    p99_ns: int | None = None
    diag: np.ndarray | None = None
    active: np.ndarray | None = None
    qp_status: np.ndarray | None = None
    daqp_exitflag: np.ndarray | None = None
    residual: np.ndarray | None = None
    least_violation: np.ndarray | None = None
    post: np.ndarray | None = None


def build(export: Export, make: str = "make", jobs: int = 1) -> Path:
    """Run ``make`` in the export folder; returns the driver's path."""
    if shutil.which(make) is None:
        raise BuildError(f"{make!r} is not on PATH; the export needs make and a C compiler")
    proc = subprocess.run(
        [make, "-C", str(export.directory), f"-j{jobs}"], capture_output=True, text=True
    )
    if proc.returncode != 0:
        raise BuildError(f"make failed in {export.directory}:\n{proc.stdout}\n{proc.stderr}")
    return export.driver


def run_driver(
    export: Export,
    rows: np.ndarray,
    repeat: int | None = None,
    prefix: list[str] | None = None,
    diag: bool = False,
    bounds: np.ndarray | None = None,
) -> DriverResult:
    """Run the built driver on ``rows`` (N, 1 + n + q + n_p).

    Args:
        repeat: pass ``--repeat K`` and parse the timing line.
        prefix: a command to run the driver under (e.g. valgrind and its options).
        diag: pass ``--diag`` and read the diagnostics rows.
        bounds: (N, 4 q) rows [lower, upper, lower_rate, upper_rate] per step
            (``--bounds``), for time-varying bounds; None keeps the exported box.
    """
    rows = np.ascontiguousarray(rows, dtype="<f8")
    if rows.ndim != 2 or rows.shape[1] != export.row_in:
        raise DimensionError(
            f"rows must have shape (N, {export.row_in}) = [t, x, u_nom, params], got {rows.shape}"
        )
    q = export.shape.q
    with tempfile.TemporaryDirectory() as tmp:
        path_in, path_out = Path(tmp) / "in.f64", Path(tmp) / "out.f64"
        rows.tofile(path_in)
        cmd = [*(prefix or []), str(export.driver), str(path_in), str(path_out)]
        path_diag = Path(tmp) / "diag.f64"
        if repeat is not None:
            cmd += ["--repeat", str(int(repeat))]
        if diag:
            cmd += ["--diag", str(path_diag)]
        if bounds is not None:
            bounds = np.ascontiguousarray(bounds, dtype="<f8")
            if bounds.shape != (rows.shape[0], 4 * q):
                raise DimensionError(
                    f"bounds must have shape (N, 4 q) = ({rows.shape[0]}, {4 * q}), "
                    f"got {bounds.shape}"
                )
            bounds.tofile(Path(tmp) / "bounds.f64")
            cmd += ["--bounds", str(Path(tmp) / "bounds.f64")]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"{' '.join(cmd)} exited {proc.returncode}:\n{proc.stderr}")
        out = np.fromfile(path_out, dtype="<f8").reshape(-1, q + 1)
        extra = {}
        if diag:
            d, k, d_post = export.shape.d, export.shape.k, export.n_post
            table = np.fromfile(path_diag, dtype="<f8").reshape(-1, d + k + 4 + d_post)
            extra = {
                "diag": table[:, :d],
                "active": table[:, d : d + k] != 0,
                "qp_status": table[:, d + k].astype(int),
                "daqp_exitflag": table[:, d + k + 1].astype(int),
                "residual": table[:, d + k + 2],
                "least_violation": table[:, d + k + 3],
                "post": table[:, d + k + 4 :],
            }
    median = p99 = None
    if repeat is not None:
        match = _TIMING.search(proc.stdout)
        if match is None:
            raise BuildError(f"no timing line in the driver's output: {proc.stdout!r}")
        median, p99 = int(match.group(1)), int(match.group(2))
    return DriverResult(out[:, :q].copy(), out[:, q].astype(int), median, p99, **extra)


def time_export(
    export: Export,
    rows: np.ndarray,
    python_step: Callable[[np.ndarray], object] | None = None,
    repeat: int = 20,
) -> dict[str, float | int | None]:
    """The exported step's time beside a Python step on the same rows (for the bench).

    Args:
        rows: (N, 1 + n + q + n_p) driver rows.
        python_step: called once per row with that row (e.g. a lambda unpacking it into
            ``flt.solve``); timed with ``time.perf_counter_ns``.
        repeat: solves of every row in the driver.

    Returns:
        ``export_median_ns``, ``export_p99_ns``, ``python_median_ns``, ``python_p99_ns``
        (None without python_step), ``code_bytes``, ``rows``.
    """
    result = run_driver(export, rows, repeat=repeat)
    py_median = py_p99 = None
    if python_step is not None:
        times = np.empty(len(rows))
        for i, row in enumerate(rows):
            start = time.perf_counter_ns()
            python_step(row)
            times[i] = time.perf_counter_ns() - start
        py_median, py_p99 = float(np.median(times)), float(np.percentile(times, 99))
    return {
        "export_median_ns": result.median_ns,
        "export_p99_ns": result.p99_ns,
        "python_median_ns": py_median,
        "python_p99_ns": py_p99,
        "code_bytes": export.code_bytes,
        "rows": len(rows),
    }
