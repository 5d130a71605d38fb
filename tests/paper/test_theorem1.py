"""Theorem 1 measured (PAPER-NOTES item 6) over 10,000 random safe states per setting.

Measured with `hocbf.paper.experiments.theorem1_rate` (same seeds), and pinned here:
- double integrator (b_F from the same HOCBF, eq. 18): QP (20) was never infeasible where
  b_F > 0, with |u| <= 1 or <= 5; the plain QP (13) was infeasible at 11.5 % of the
  states with |u| <= 1.
- arm with the energy barrier (QP 55: b's row, b_F from b_D): 87 of 8,284 b_F > 0 states
  (1.05 %) infeasible with |u| <= 1 and 10 of 9,983 with |u| <= 5. Every one is a state
  where b's own row has no point in the box: b_F > 0 for b_D does not cover b's row, so
  Remark 6's claim does not hold there. They are saved as regression cases.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from hocbf.paper.theorem1 import measure_theorem1
from hocbf.paper.theorem1_cases import CASES, sample_states
from hocbf.qp import QPStatus

# name: (states with b_F > 0, plain QP (13) infeasible, QP (20) infeasible with b_F > 0)
MEASURED = {
    "double_integrator_u1": (9140, 1148, 0),
    "double_integrator_u5": (10000, 0, 0),
    "arm_u1": (8284, 840, 87),
    "arm_u5": (9983, 10, 10),
}
COUNTEREXAMPLES = json.loads(
    (Path(__file__).parent / "data" / "theorem1_counterexamples.json").read_text()
)


@pytest.mark.parametrize("name", sorted(CASES))
def test_measured_infeasibility_counts(name):
    plain, guaranteed, sampler = CASES[name]()
    m = measure_theorem1(plain, guaranteed, sample_states(sampler, plain, 10000, seed=1))
    positive, plain_bad, guaranteed_bad = MEASURED[name]
    # states near a tie can flip on round-off between machines: allow a handful
    assert m.n_b_F_positive == pytest.approx(positive, abs=5)
    assert m.plain_infeasible == pytest.approx(plain_bad, abs=5)
    assert m.guaranteed_infeasible == pytest.approx(guaranteed_bad, abs=3)
    if name.startswith("double_integrator"):
        assert m.guaranteed_infeasible == 0


@pytest.mark.parametrize("name", ["arm_u1", "arm_u5"])
def test_saved_counterexamples_stay_infeasible_for_the_stated_reason(name):
    plain, guaranteed, _ = CASES[name]()
    cases = COUNTEREXAMPLES[name]
    assert cases, "the measurement found counterexamples; they must be saved"
    for case in cases:
        x = np.array(case["x"])
        res = guaranteed.solve(0.0, x, np.zeros(3))
        assert res.info["b_F"] > 0 and res.status is QPStatus.INFEASIBLE
        assert case["explanation"].startswith("row_incompatible_with_box")
        assert plain.solve(0.0, x, np.zeros(3)).status is QPStatus.INFEASIBLE
