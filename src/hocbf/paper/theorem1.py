"""Theorem 1 as a measured claim: how often is QP (20) infeasible although b_F > 0?

PAPER-NOTES item 6: the proof argues along single axes, so the claim is measured. For each
state we solve the plain QP (13) and the feasibility-guaranteed QP (20) with k_F from
(22), both verified, and count certified-infeasible answers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hocbf.filters.feasibility_filter import FeasibilityGuaranteedFilter
from hocbf.filters.hocbf_filter import HOCBFFilter
from hocbf.qp import QPStatus


@dataclass(frozen=True)
class Theorem1Measurement:
    """Counts over the states tried.

    Attributes:
        n_states: states evaluated (all in the safe set b >= 0).
        n_b_F_positive: of those, states with b_F > 0 (where Theorem 1 applies).
        plain_infeasible: certified-infeasible QP (13) among all states.
        guaranteed_infeasible: certified-infeasible QP (20) among the b_F > 0 states.
        remark2: states where Remark 2 fired.
        counterexamples: (k, n) states with b_F > 0 whose QP (20) was infeasible.
    """

    n_states: int
    n_b_F_positive: int
    plain_infeasible: int
    guaranteed_infeasible: int
    remark2: int
    counterexamples: np.ndarray = field(repr=False)

    @property
    def guaranteed_rate(self) -> float:
        return self.guaranteed_infeasible / max(1, self.n_b_F_positive)

    @property
    def plain_rate(self) -> float:
        return self.plain_infeasible / max(1, self.n_states)


def measure_theorem1(
    plain: HOCBFFilter,
    guaranteed: FeasibilityGuaranteedFilter,
    states: np.ndarray,
    t: float = 0.0,
) -> Theorem1Measurement:
    """Solve both QPs at every state (rows of ``states``), with u_nom = 0."""
    u_nom = np.zeros(plain.system.n_controls)
    plain_bad = guaranteed_bad = positive = remark2 = 0
    counterexamples = []
    for x in states:
        if plain.solve(t, x, u_nom).status is QPStatus.INFEASIBLE:
            plain_bad += 1
        res = guaranteed.solve(t, x, u_nom)
        remark2 += bool(res.info["remark2"])
        if res.info["b_F"] > 0:
            positive += 1
            if res.status is QPStatus.INFEASIBLE:
                guaranteed_bad += 1
                counterexamples.append(x)
    return Theorem1Measurement(
        n_states=len(states),
        n_b_F_positive=positive,
        plain_infeasible=plain_bad,
        guaranteed_infeasible=guaranteed_bad,
        remark2=remark2,
        counterexamples=np.array(counterexamples).reshape(-1, states.shape[1]),
    )
