"""Theorem 1 on the arm (QP 55) with each b_F source and k_F rule, over the states of
tests/paper/test_theorem1.py (10,000 safe states, seed 1).

    python -m hocbf.paper.experiments.theorem1_variants [--n 10000]

Per (bound, b_F_from, k_F_method): states with b_F > 0, certified-infeasible QPs among
them and overall, Remark 2 steps, Remark 2 steps with a weakened inner alpha.
"""

import argparse

import numpy as np

from hocbf import HOCBF, EnergyBarrier, FeasibilityGuaranteedFilter, InputBounds, Linear  # noqa: E402
from hocbf.paper.theorem1_cases import ARM, CASES, sample_states
from hocbf.qp import QPStatus  # noqa: E402


def measure(u_max: float, b_F_from: str, k_F_method: str, states: np.ndarray) -> dict:
    bar = HOCBF(ARM.system, ARM.obstacle_barrier((-1.0, 2.0), 0.1), [Linear(14.0), Linear(4.0)])
    flt = FeasibilityGuaranteedFilter(
        ARM.system, EnergyBarrier(bar, 1.0, b_F_from=b_F_from),
        InputBounds([-u_max] * 3, [u_max] * 3), k_F0=1.85, compile="vm", k_F_method=k_F_method,
    )  # fmt: skip
    out = {"b_F_positive": 0, "infeasible_b_F_positive": 0, "infeasible": 0, "remark2": 0,
           "weakened": 0}  # fmt: skip
    for x in states:
        res = flt.solve(0.0, x, np.zeros(3))
        bad = res.status is QPStatus.INFEASIBLE
        out["infeasible"] += bad
        out["remark2"] += bool(res.info["remark2"])
        out["weakened"] += bool(res.info["weakened"])
        if res.info["b_F"] > 0:
            out["b_F_positive"] += 1
            out["infeasible_b_F_positive"] += bad
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=10000)
    args = ap.parse_args()
    for name, u_max in (("arm_u1", 1.0), ("arm_u5", 5.0)):
        plain, _, sampler = CASES[name]()
        states = sample_states(sampler, plain, args.n, seed=1)
        for b_F_from in ("energy", "row"):
            for method in ("paper", "exact"):
                print(name, b_F_from, method, measure(u_max, b_F_from, method, states), flush=True)


if __name__ == "__main__":
    main()
