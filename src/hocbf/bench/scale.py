"""`hocbf bench`'s scaling rows (issue 22): step and compile cost against the number of
barriers N (discs on a ring, planar double integrator) for QP (13) and QP (20).

Each row: the step's SX instruction count (its shared per-barrier parts included; this is
repeatable where times are not), the time to build the step (CasADi) and its cold
compile time (an empty cache; wall and CPU, gcc included), the median ``flt.solve`` and
the median ``daqp.solve`` on the same QPs (built beforehand), timed side by side. The
256-disc target is on the cold start a user waits for: build and compile, CPU seconds
(a loaded machine inflates the wall times several fold).
"""

from __future__ import annotations

import os
import resource
import tempfile
import time
from typing import Any

import numpy as np

from hocbf.bench.timing import summary_us, time_calls

# Issue 22's targets: QP (20) with 64 discs, and compile of 256 discs [us, s].
FEAS64_STEP_US, FEAS64_COMPILE_S, N256_COMPILE_S = 20.0, 10.0, 30.0
# The numbers of discs of a full run (a quick run takes the first two).
COUNTS = (4, 8, 16, 32, 64, 128, 256)


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children (gcc): a compile's cost that
    a loaded machine does not inflate the way it inflates wall time."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def _daqp_step(flt: Any, args: list[tuple]) -> Any:
    import daqp

    data = {}
    for t, x, u in args:
        qp = flt.build_qp(t, x, u)
        k = qp.A.shape[0]
        upper, lower = np.r_[qp.upper, np.full(k, np.inf)], np.r_[qp.lower, qp.c]
        sense = np.zeros(qp.n + k, dtype=np.intc)
        data[id(x)] = (qp.H, qp.q, np.ascontiguousarray(qp.A), upper, lower, sense)
    return lambda t, x, u: daqp.solve(*data[id(x)])


def scale_row(kind: str, n: int, n_samples: int) -> dict[str, Any]:
    """One row: ``kind`` "plain" (QP 13) or "feasibility" (QP 20) with n discs."""
    import hocbf
    from hocbf.bench.studies import ring_barriers

    system, barriers = ring_barriers(n)
    box = hocbf.InputBounds([-2.0, -2.0], [2.0, 2.0])
    make = hocbf.HOCBFFilter if kind == "plain" else hocbf.FeasibilityGuaranteedFilter
    rng = np.random.default_rng(3)
    args = [
        (0.0, np.r_[rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 2)], rng.uniform(-2, 2, 2))
        for _ in range(n_samples)
    ]
    before = os.environ.get("HOCBF_CACHE_DIR")
    with tempfile.TemporaryDirectory(prefix="hocbf-scale-") as cold:
        os.environ["HOCBF_CACHE_DIR"] = cold  # a cold compile: nothing cached
        try:
            t0, cpu0 = time.perf_counter(), _cpu_s()
            flt = make(system, barriers, box, compile="jit")
            step = flt.step
            build_s, build_cpu_s = time.perf_counter() - t0, _cpu_s() - cpu0
            t1, cpu1 = time.perf_counter(), _cpu_s()
            flt.solve(*args[0])
            compile_s, compile_cpu_s = time.perf_counter() - t1, _cpu_s() - cpu1
        finally:
            if before is None:
                os.environ.pop("HOCBF_CACHE_DIR", None)
            else:
                os.environ["HOCBF_CACHE_DIR"] = before
    raw = _daqp_step(flt, args)
    solve, daqp_t = [], []
    for _ in range(3):  # interleaved, so both see the same machine load
        solve.append(time_calls(flt.solve, args)[0])
        daqp_t.append(time_calls(raw, args)[0])
    ours, theirs = summary_us(np.concatenate(solve)), summary_us(np.concatenate(daqp_t))
    return {
        "filter": kind, "barriers": n, "rows": step.k, "instructions": step.n_instructions,
        "parts": len(step.parts), "build_s": build_s, "build_cpu_s": build_cpu_s,
        "compile_s": compile_s, "compile_cpu_s": compile_cpu_s,
        "cold_cpu_s": build_cpu_s + compile_cpu_s,
        "median_us": ours["median_us"], "p99_us": ours["p99_us"],
        "daqp_median_us": theirs["median_us"],
        "ratio": ours["median_us"] / theirs["median_us"],
    }  # fmt: skip


def scale_rows(counts: tuple[int, ...], n_samples: int) -> list[dict[str, Any]]:
    """Rows for both filters at each N in ``counts``."""
    return [scale_row(kind, n, n_samples) for n in counts for kind in ("plain", "feasibility")]


def scale_targets(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Issue 22's targets on the rows that were run (cold start: build + compile CPU)."""
    out = []
    for r in rows:
        if r["filter"] == "feasibility" and r["barriers"] == 64:
            out.append({"case": "QP (20), 64 discs: step", "statistic": "median_us",
                        "value_us": r["median_us"], "limit_us": FEAS64_STEP_US,
                        "met": bool(r["median_us"] <= FEAS64_STEP_US)})  # fmt: skip
            out.append({"case": "QP (20), 64 discs: cold start", "statistic": "cold_cpu_s",
                        "value_s": r["cold_cpu_s"], "limit_s": FEAS64_COMPILE_S,
                        "met": bool(r["cold_cpu_s"] <= FEAS64_COMPILE_S)})  # fmt: skip
        if r["barriers"] == 256:
            out.append({"case": f"{r['filter']}, 256 discs: cold start",
                        "statistic": "cold_cpu_s", "value_s": r["cold_cpu_s"],
                        "limit_s": N256_COMPILE_S,
                        "met": bool(r["cold_cpu_s"] <= N256_COMPILE_S)})  # fmt: skip
    return out


def scale_slopes(rows: list[dict[str, Any]], n_min: int = 16) -> dict[str, dict[str, float]]:
    """Per filter, the log-log slope against N (N >= n_min) of the cold start (CPU), of
    the step's instructions and of the step's cost above daqp.solve's: 1 is linear,
    above 1 superlinear."""
    out: dict[str, dict[str, float]] = {}
    for kind in sorted({r["filter"] for r in rows}):
        own = sorted((r["barriers"], r) for r in rows if r["filter"] == kind)
        own = [(n, r) for n, r in own if n >= n_min]
        if len(own) < 2:
            continue
        n = np.log([b for b, _ in own])
        over = [max(r["median_us"] - r["daqp_median_us"], 1e-3) for _, r in own]
        out[kind] = {
            "cold_cpu_s": float(np.polyfit(n, np.log([r["cold_cpu_s"] for _, r in own]), 1)[0]),
            "instructions": float(np.polyfit(n, np.log([r["instructions"] for _, r in own]), 1)[0]),
            "step_over_daqp_us": float(np.polyfit(n, np.log(over), 1)[0]),
        }  # fmt: skip
    return out
