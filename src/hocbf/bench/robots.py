"""`hocbf bench`'s robot rows (issue 12): the 7-DOF Panda from the test URDF, a tool-vs-sphere
HOCBF row under 40 % of its torque limits, as the plain QP (13) and the paper's QP (55).

Each filter's ``flt.solve`` is timed in rounds alternating with ``daqp.solve`` alone on the
same QPs (built beforehand), and QP (55) is also exported to C and timed there (issue 22:
at most 1.4x daqp.solve and 2 us exported)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from hocbf.bench.timing import time_calls

# Issue 12's targets [us] and the compile limit [s]; issue 22's: QP (55) at most this many
# times daqp.solve on the same QPs, and its exported C step at most this many ns.
PLAIN_TARGET_US, QP55_TARGET_US, COMPILE_TARGET_S = 8.0, 20.0, 20.0
QP55_DAQP_RATIO, QP55_EXPORT_TARGET_NS = 1.4, 2000.0
ROUNDS = 5
PANDA = Path(__file__).resolve().parents[3] / "tests" / "robots" / "data" / "panda7.urdf"


def panda_rows(n: int) -> list[dict[str, Any]]:
    """Build, compile and per-step times of both filters on n seeded states (needs
    hocbf[urdf] and the repository's test URDF; rows say why when either is missing)."""
    import hocbf

    if not PANDA.exists():
        return [{"robot": "panda7", "error": f"no URDF at {PANDA} (a source checkout has it)"}]
    try:
        from hocbf.robots import Manipulator, Point, sphere_barriers
    except ImportError as err:
        return [{"robot": "panda7", "error": f"hocbf[urdf] is not installed ({err})"}]
    started = time.perf_counter()
    robot = Manipulator.from_urdf(PANDA)
    system = robot.system
    lo, hi = robot.bounds.at(0.0)
    bounds = hocbf.InputBounds(0.4 * lo, 0.4 * hi)
    (h,) = sphere_barriers(robot, [Point("panda_tcp")], np.array([0.45, 0.0, 0.45]), 0.08)
    row = hocbf.HOCBF(system, h, [hocbf.Linear(10.0), hocbf.Linear(10.0)], name="tool")
    build_s = time.perf_counter() - started
    rng = np.random.default_rng(0)
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.8])
    states = [
        (np.r_[q0 + rng.uniform(-0.3, 0.3, 7), rng.uniform(-0.5, 0.5, 7)], rng.uniform(-5, 5, 7))
        for _ in range(n)
    ]
    energy = hocbf.EnergyBarrier(row, alpha_e=20.0, closed_form=True)
    makers = {
        "plain QP (13)": (lambda: hocbf.HOCBFFilter(system, row, bounds), PLAIN_TARGET_US),
        "QP (55)": (
            lambda: hocbf.FeasibilityGuaranteedFilter(system, energy, bounds, k_F0=1.0),
            QP55_TARGET_US,
        ),
    }
    out = []
    for name, (make, target) in makers.items():
        flt = make()
        t0 = time.perf_counter()
        flt.solve(0.0, *states[0])  # builds the step and compiles it (or loads the cache)
        compile_s = time.perf_counter() - t0
        step_times, daqp_times = _alternating(flt, states)
        median, daqp_median = np.median(step_times), np.median(daqp_times)
        row = {
            "robot": "panda7", "filter": name, "build_s": build_s, "compile_s": compile_s,
            "compiled": flt.compiled, "instructions": flt.step.n_instructions,
            "instructions_lazy": flt.step.n_lazy_instructions,
            "median_us": float(1e6 * median), "p99_us": float(1e6 * np.percentile(step_times, 99)),
            "target_us": target, "daqp_median_us": float(1e6 * daqp_median),
            "daqp_ratio": float(median / daqp_median),
            "met": bool(median * 1e6 <= target and compile_s <= COMPILE_TARGET_S),
        }  # fmt: skip
        if name == "QP (55)":
            row["daqp_ratio_target"] = QP55_DAQP_RATIO
            row["daqp_ratio_met"] = bool(row["daqp_ratio"] <= QP55_DAQP_RATIO)
            row["export"] = _export(flt, states)
        out.append(row)
    return out


def _alternating(flt: Any, states: list) -> tuple[np.ndarray, np.ndarray]:
    """flt.solve and daqp.solve alone on the same QPs, in ROUNDS alternating slices [s]."""
    import daqp

    problems = []
    for x, u in states:
        qp = flt.build_qp(0.0, x, u)
        k = qp.A.shape[0]
        upper = np.concatenate([qp.upper, np.full(k, np.inf)])
        lower = np.concatenate([qp.lower, qp.c])
        sense = np.zeros(qp.n + k, dtype=np.intc)
        problems.append((qp.H, qp.q, np.ascontiguousarray(qp.A), upper, lower, sense))
    steps, raws = [], []
    for r in range(ROUNDS):
        part = slice(r * len(states) // ROUNDS, (r + 1) * len(states) // ROUNDS)
        steps.append(time_calls(flt.solve, [(0.0, x, u) for x, u in states[part]])[0])
        raws.append(time_calls(daqp.solve, problems[part])[0])
    return np.concatenate(steps), np.concatenate(raws)


def _export(flt: Any, states: list) -> dict[str, Any]:
    """The exported C step's median on the same states (needs make and a C compiler)."""
    from hocbf.export import time_filter_export

    rows = np.array([np.concatenate([[0.0], x, u]) for x, u in states])
    try:
        res = time_filter_export(flt, rows, repeat=20)
    except Exception as err:  # no compiler or make here: reported, not fatal
        return {"error": f"{type(err).__name__}: {err}"}
    return {**res, "target_ns": QP55_EXPORT_TARGET_NS,
            "met": bool(res["export_median_ns"] <= QP55_EXPORT_TARGET_NS)}  # fmt: skip
