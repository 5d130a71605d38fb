"""`hocbf bench`'s robot rows (issue 12): the 7-DOF Panda from the test URDF, a tool-vs-sphere
HOCBF row under 40 % of its torque limits, as the plain QP (13) and the paper's QP (55)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

# Issue 12's targets [us] and the compile limit [s].
PLAIN_TARGET_US, QP55_TARGET_US, COMPILE_TARGET_S = 8.0, 20.0, 20.0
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
        times = np.empty(n)
        for i, (x, u) in enumerate(states):
            t1 = time.perf_counter()
            flt.solve(0.0, x, u)
            times[i] = time.perf_counter() - t1
        out.append({
            "robot": "panda7", "filter": name, "build_s": build_s, "compile_s": compile_s,
            "compiled": flt.compiled, "instructions": flt.step_function.n_instructions(),
            "median_us": float(1e6 * np.median(times)),
            "p99_us": float(1e6 * np.percentile(times, 99)), "target_us": target,
            "met": bool(np.median(times) * 1e6 <= target and compile_s <= COMPILE_TARGET_S),
        })  # fmt: skip
    return out
