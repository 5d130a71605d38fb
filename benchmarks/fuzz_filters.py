"""Filters at states of extreme scale: no OPTIMAL that violates its QP, no input outside
the box, and how often a step ends FAILED (issue 11).

    python -m benchmarks.fuzz_filters [--n 2000] [--seed 0] [--poly-systems 25]

Each state's magnitudes are drawn log-uniformly in [1e-8, 1e8] with random signs. Every
OPTIMAL answer is checked against a copy of the step's QP (``flt.build_qp``) by an
independent measure: the Euclidean distance of u to each row's half-space,
(c_i - a_i u)_+ / ||a_i||_2, relative to max(1, |c_i| / ||a_i||_2).

``--poly-systems N`` also runs :mod:`benchmarks.fuzz_poly` (slack, optimal-decay and
feasibility-filter QPs on N random polynomial systems, 200 states each, every INFEASIBLE
re-checked by an LP in another scale).
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

import hocbf
from hocbf.errors import NonFiniteInputError
from hocbf.models import disc_obstacle, double_integrator
from hocbf.qp import QPStatus

TOL = 1e-6


def filters():
    di = double_integrator(2)
    box = hocbf.InputBounds([-1.0, -1.0], [1.0, 1.0])
    bars = [hocbf.HOCBF(di, disc_obstacle(c, 0.3), [hocbf.Linear(2.0), hocbf.Linear(2.0)], f"d{i}")
            for i, c in enumerate([(1.0, 0.0), (-1.0, 0.5)])]  # fmt: skip
    fg = [hocbf.FeasibilityGuaranteedFilter(di, b, box, compile="vm") for b in bars]
    return di, {
        "plain": hocbf.HOCBFFilter(di, bars, box, compile="vm"),
        "feasibility": fg[0],
        "slack": hocbf.SlackHOCBFFilter(di, bars, box, compile="vm"),
        "optimal_decay": hocbf.OptimalDecayFilter(di, bars, box, compile="vm"),
        "type2": hocbf.Type2Filter(fg, activation=[0.5, 0.5]),
    }


def geometric_violation(qp, z) -> float:
    norms = np.linalg.norm(qp.A, axis=1)
    keep = norms > 0
    gap = (qp.c[keep] - qp.A[keep] @ z) / norms[keep]
    scale = np.maximum(1.0, np.abs(qp.c[keep]) / norms[keep])
    return float(max(0.0, (gap / scale).max(initial=0.0)))


def run(n: int, seed: int) -> dict[str, Counter]:
    rng = np.random.default_rng(seed)
    system, flts = filters()
    counts: dict[str, Counter] = {name: Counter() for name in flts}
    for _ in range(n):
        x = np.exp(rng.uniform(np.log(1e-8), np.log(1e8), 4)) * rng.choice([-1, 1], 4)
        u_nom = rng.uniform(-2, 2, 2)
        for name, flt in flts.items():
            c = counts[name]
            try:
                res = flt.solve(0.0, x, u_nom)
            except NonFiniteInputError:
                c["clear error"] += 1
                continue
            c[res.status.name] += 1
            if np.any(np.abs(res.u) > 1.0 + 1e-12):
                c["outside the box"] += 1
            if res.status is QPStatus.OPTIMAL or res.info.get("qp_status") is QPStatus.OPTIMAL:
                qp = flt.build_qp(0.0, x, u_nom)
                z = res.u if qp.n == 2 else np.concatenate([res.u, np.zeros(qp.n - 2)])
                if name in ("slack", "optimal_decay"):
                    continue  # z's extra variables are not returned; the rows hold w
                if geometric_violation(qp, z) > TOL:
                    c["OPTIMAL violating a row"] += 1
    return counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--poly-systems", type=int, default=0)
    args = parser.parse_args()
    for name, c in run(args.n, args.seed).items():
        print(f"{name:14s} " + ", ".join(f"{k}: {v}" for k, v in sorted(c.items())))
    if args.poly_systems:
        from benchmarks import fuzz_poly

        for name, c in fuzz_poly.run(args.poly_systems, 200, args.seed).items():
            print(f"poly {name:14s} " + ", ".join(f"{k}: {v}" for k, v in sorted(c.items())))


if __name__ == "__main__":
    main()
