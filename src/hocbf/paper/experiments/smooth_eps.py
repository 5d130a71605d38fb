"""The smooth box term's eps on case 1 and case 2: largest one-step input jump and min b.

    python -m hocbf.paper.experiments.smooth_eps [--eps 0.05 0.2 0.5]

Runs `proposed_smooth_b_F` with `hocbf.paper.scenarios.arm.SMOOTH_EPS` set to each eps [rad/s].
"""

import argparse
import dataclasses

import numpy as np

from hocbf.paper.scenarios import arm, get_scenario, run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--eps", type=float, nargs="+", default=[0.05, 0.2, 0.5])
    args = ap.parse_args()
    for name in ("case1", "case2"):
        sc = dataclasses.replace(get_scenario(name), compile="vm")
        for eps in args.eps:
            arm.VARIANT_OPTIONS["proposed_smooth_b_F"] = ({"smooth_eps": eps}, {})
            res = run(sc, "proposed_smooth_b_F")
            jump = float(np.abs(np.diff(res.trajectory.u, axis=0)).max())
            m = res.metrics
            print(name, f"eps={eps:g}", f"max_jump={jump:.4f}", f"min_b={min(m['min_b']):.5f}",
                  f"infeasible={m['infeasible_qps']}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
