"""Measure Theorem 1 over random safe states on two systems and two bound settings.

python -m hocbf.paper.experiments.theorem1_rate --n 10000 --save FILE.json
"""

import argparse
import json
from pathlib import Path

from hocbf.paper.theorem1 import measure_theorem1  # noqa: E402
from hocbf.paper.theorem1_cases import CASES, sample_states
from hocbf.qp import QPStatus  # noqa: E402


def explain(plain, x):
    """Why QP (20) is infeasible at x although b_F > 0."""
    if plain.solve(0.0, x, 0 * plain.bounds.at(0.0)[0]).status is QPStatus.INFEASIBLE:
        return (
            "row_incompatible_with_box: the HOCBF row of b alone has no point in the box; "
            "b_F is derived from the energy barrier b_D, so b_F > 0 does not cover b's row"
        )
    return (
        "feasibility_row_cuts_off: b's row meets the box, but the feasibility row with "
        "k_F from (22) removes every common point (the proof's per-axis argument fails)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10000)
    parser.add_argument("--save", type=Path)
    args = parser.parse_args()
    saved = {}
    for name, make in CASES.items():
        plain, guaranteed, sampler = make()
        states = sample_states(sampler, plain, args.n, seed=1)
        m = measure_theorem1(plain, guaranteed, states)
        print(
            f"{name:24s} states={m.n_states} b_F>0={m.n_b_F_positive} "
            f"plain infeasible={m.plain_infeasible} ({100 * m.plain_rate:.2f} %) "
            f"guaranteed infeasible={m.guaranteed_infeasible} ({100 * m.guaranteed_rate:.3f} %)"
            f" remark2={m.remark2}"
        )
        saved[name] = [
            {"x": x.tolist(), "explanation": explain(plain, x)} for x in m.counterexamples
        ]
    if args.save:
        args.save.write_text(json.dumps(saved, indent=1))


if __name__ == "__main__":
    main()
