"""Median per-call time of the hot calls on the double integrator and the arm.

    python benchmarks/per_call.py [--n 10000]

Run on a quiet machine; the numbers are medians over n calls at varied states.
"""

import argparse
import time

import numpy as np

import hocbf
from hocbf.models import PlanarArm3, disc_obstacle, double_integrator


def median_us(fn, args_list):
    times = np.empty(len(args_list))
    for i, args in enumerate(args_list):
        t0 = time.perf_counter()
        fn(*args)
        times[i] = time.perf_counter() - t0
    return 1e6 * np.median(times), 1e6 * np.percentile(times, 99)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10000)
    n = parser.parse_args().n
    rng = np.random.default_rng(0)

    di = double_integrator(2)
    bar = hocbf.HOCBF(di, disc_obstacle((1.0, 0.0), 0.4), [hocbf.Linear(2.0), hocbf.Linear(3.0)])
    box = hocbf.InputBounds([-2.0, -2.0], [2.0, 2.0])
    plain = hocbf.HOCBFFilter(di, bar, box)
    fg = hocbf.FeasibilityGuaranteedFilter(di, bar, box, k_F0=1.0)
    xs = [np.concatenate([rng.uniform(-2, 0, 2), rng.uniform(-1, 1, 2)]) for _ in range(n)]
    u0 = np.zeros(2)
    rows = {
        "double integrator: barrier.constraint(x)": median_us(bar.constraint, [(x,) for x in xs]),
        "double integrator: HOCBFFilter.solve": median_us(plain.solve, [(0.0, x, u0) for x in xs]),
        "double integrator: FeasibilityGuaranteedFilter.solve": median_us(
            fg.solve, [(0.0, x, u0) for x in xs]
        ),
    }
    arm = PlanarArm3()
    b = hocbf.HOCBF(
        arm.system, arm.obstacle_barrier((-1.0, 2.0), 0.1), [hocbf.Linear(14.0), hocbf.Linear(4.0)]
    )
    box3 = hocbf.InputBounds([-5.0] * 3, [5.0] * 3)
    arm_fg = hocbf.FeasibilityGuaranteedFilter(
        arm.system, hocbf.EnergyBarrier(b, 1.0), box3, k_F0=1.85
    )
    xa = [np.concatenate([[0.45, 0, 0.6] + rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.5, 0.5, 3)])
          for _ in range(n)]
    u3 = np.zeros(3)
    rows["arm: barrier.constraint(x)"] = median_us(b.constraint, [(x,) for x in xa])
    rows["arm: FeasibilityGuaranteedFilter.solve (QP 55)"] = median_us(
        arm_fg.solve, [(0.0, x, u3) for x in xa]
    )
    print(f"{'call':55s} {'median [us]':>12s} {'p99 [us]':>10s}")
    for name, (med, p99) in rows.items():
        print(f"{name:55s} {med:12.1f} {p99:10.1f}")


if __name__ == "__main__":
    main()
