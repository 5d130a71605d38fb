"""Median and p99 per-call time of the hot calls on the double integrator and the arm.

    python -m benchmarks.per_call [--n 10000]

Each filter is timed on its compiled path (the default) and on the general path (the
VM terms, a QP object and solve_qp), plus the infeasible and Remark 2 steps. Run on a
quiet machine; the numbers are over n calls at varied states. ``hocbf bench`` gives the
full comparison with reference implementations.
"""

import argparse
import time

import numpy as np

import hocbf
from hocbf.filters.driver import interpret
from hocbf.filters.result import FilterResult
from hocbf.models import PlanarArm3, disc_obstacle, double_integrator
from hocbf.qp import solve_qp


def stats_us(fn, args_list):
    times = np.empty(len(args_list))
    for i, args in enumerate(args_list):
        t0 = time.perf_counter()
        fn(*args)
        times[i] = time.perf_counter() - t0
    return 1e6 * np.median(times), 1e6 * np.percentile(times, 99)


def general(flt):
    """The filter's step without the compiled path."""

    def step(t, x, u):
        qp = flt.build_qp(t, x, u)
        z, status = interpret(qp, solve_qp(qp, "daqp"), flt.on_infeasible, {})
        return FilterResult(z[: len(u)], status, {})

    return step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10000)
    n = parser.parse_args().n
    rng = np.random.default_rng(0)

    di = double_integrator(2)
    bar = hocbf.HOCBF(di, disc_obstacle((1.0, 0.0), 0.4), [hocbf.Linear(2.0), hocbf.Linear(3.0)])
    bar2 = hocbf.HOCBF(di, disc_obstacle((1.0, 0.5), 0.3), [hocbf.Linear(2.0), hocbf.Linear(3.0)])
    box = hocbf.InputBounds([-2.0, -2.0], [2.0, 2.0])
    plain = hocbf.HOCBFFilter(di, bar, box)
    plain2 = hocbf.HOCBFFilter(di, [bar, bar2], box)
    fg = hocbf.FeasibilityGuaranteedFilter(di, bar, box, k_F0=1.0)
    xs = [np.concatenate([rng.uniform(-2, 0, 2), rng.uniform(-1, 1, 2)]) for _ in range(n)]
    u0 = np.zeros(2)
    few = max(n // 20, 50)
    di_args = [(0.0, x, u0) for x in xs]
    rows = {
        "double integrator: barrier.constraint(x)": stats_us(bar.constraint, [(x,) for x in xs]),
        "double integrator: HOCBFFilter.solve": stats_us(plain.solve, di_args),
        "double integrator: HOCBFFilter general path": stats_us(general(plain), di_args[:few]),
        "double integrator: FeasibilityGuaranteedFilter.solve": stats_us(fg.solve, di_args),
        "double integrator: FG general path": stats_us(general(fg), di_args[:few]),
    }
    bad = [(0.0, np.array([0.3, 0.0, 1.75, 0.0]), u0)] * few  # too fast to brake
    rows["double integrator: infeasible step, 1 row"] = stats_us(plain.solve, bad)
    rows["double integrator: infeasible step, 2 rows"] = stats_us(plain2.solve, bad)
    wall = hocbf.HOCBF(
        double_integrator(1), lambda x: 1 - x[0], [hocbf.Linear(4.0), hocbf.Linear(1.0)]
    )
    fg_wall = hocbf.FeasibilityGuaranteedFilter(wall.system, wall, hocbf.InputBounds([-0.1], [0.1]))
    at_zero = np.array([0.5, (4.0 * 0.5 + 0.1) / 5.0])  # b_F = 0: Remark 2 fires
    rows["1-D wall: Remark 2 step"] = stats_us(fg_wall.solve, [(0.0, at_zero, [0.0])] * few)

    arm = PlanarArm3()
    b = hocbf.HOCBF(
        arm.system, arm.obstacle_barrier((-1.0, 2.0), 0.1), [hocbf.Linear(14.0), hocbf.Linear(4.0)]
    )
    box3 = hocbf.InputBounds([-5.0] * 3, [5.0] * 3)
    arm_fg = hocbf.FeasibilityGuaranteedFilter(
        arm.system, hocbf.EnergyBarrier(b, 1.0), box3, k_F0=1.85
    )
    xa = [
        np.concatenate([[0.45, 0, 0.6] + rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.5, 0.5, 3)])
        for _ in range(n)
    ]
    u3 = np.zeros(3)
    arm_args = [(0.0, x, u3) for x in xa]
    rows["arm: barrier.constraint(x)"] = stats_us(b.constraint, [(x,) for x in xa])
    rows["arm: FeasibilityGuaranteedFilter.solve (QP 55)"] = stats_us(arm_fg.solve, arm_args)
    rows["arm: FG general path"] = stats_us(general(arm_fg), arm_args[:few])
    print(f"{'call':55s} {'median [us]':>12s} {'p99 [us]':>10s}")
    for name, (med, p99) in rows.items():
        print(f"{name:55s} {med:12.1f} {p99:10.1f}")


if __name__ == "__main__":
    main()
