"""The exact feasibility gain against scipy's LP in (u, k) over N states per case.

    python tests/filters/exact_gain_lp.py --n 10000

Per case (tests/filters/test_exact_gain.py): states where Theorem 1's k_F rule applies,
where some k makes QP (20) feasible (LP), the largest |k_exact - k_LP|, the exact gain
above QP (22)'s anywhere, the largest k of each rule, and states where QP (22)'s k leaves
QP (20) infeasible although some k would not.
"""

import argparse
import time

import numpy as np
from lp_oracle import least_k_linprog, step_rows  # noqa: E402
from test_exact_gain import CASES, K_F0  # noqa: E402


def measure(name: str, n: int) -> dict:
    make, sample = CASES[name]
    paper, exact, _ = make()
    xs = sample(n, seed=3)
    rows = step_rows(exact, xs)
    diag = rows["diag"]
    k = diag["k_F"]
    k_paper = step_rows(paper, xs)["diag"]["k_F"]
    drift = -rows["d"] - k * diag["b_F"]
    applies = (diag["b_F"] > 0) & np.isin(diag["k_F_rule"], [0, 6, 7])
    some = err = above = paper_fails = 0
    for i in np.flatnonzero(applies):
        want = least_k_linprog(
            rows["a"][i], rows["c"][i], rows["g"][i], diag["b_F"][i], -drift[i], K_F0,
            rows["lower"], rows["upper"],
        )  # fmt: skip
        if np.isfinite(want):
            some += 1
            err = max(err, abs(k[i] - want) / max(1.0, abs(want)))
            above += k[i] > k_paper[i] * (1 + 1e-9) + 1e-9
            paper_fails += k_paper[i] < want * (1 - 1e-9) - 1e-9
        else:
            assert diag["k_F_rule"][i] == 7, (name, i)
    return {
        "states": n, "rule_applies": int(applies.sum()), "some_k_feasible": some,
        "max_rel_err_vs_lp": err, "exact_above_paper": int(above),
        "paper_k_infeasible_where_some_k_is": int(paper_fails),
        "k_exact_max": float(np.max(k[applies])), "k_paper_max": float(np.max(k_paper[applies])),
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=10000)
    args = ap.parse_args()
    for name in sorted(CASES):
        t = time.perf_counter()
        out = measure(name, args.n)
        print(name, out, f"{time.perf_counter() - t:.1f} s", flush=True)


if __name__ == "__main__":
    main()
