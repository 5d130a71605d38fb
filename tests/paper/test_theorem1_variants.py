"""The stored Theorem 1 counterexamples (all 97) under the issue-14 variants: b_F from the
row QP (55) holds removes every infeasible QP, through Remark 2 (reported, with its
weakened flag); the exact gain cannot help where the row misses the box."""

import json
from pathlib import Path

import numpy as np
import pytest

from hocbf import HOCBF, EnergyBarrier, FeasibilityGuaranteedFilter, InputBounds, Linear
from hocbf.models import PlanarArm3
from hocbf.qp import QPStatus

ARM = PlanarArm3()
DATA = json.loads((Path(__file__).parent / "data" / "theorem1_counterexamples.json").read_text())
BOUND = {"arm_u1": 1.0, "arm_u5": 5.0}
# measured: (infeasible QPs, Remark 2 fired, an inner alpha weakened) of the stored states
MEASURED = {
    ("arm_u1", "energy"): (87, 0, 0),
    ("arm_u1", "row"): (0, 87, 31),
    ("arm_u5", "energy"): (10, 0, 0),
    ("arm_u5", "row"): (0, 10, 2),
}


def make(name, b_F_from, **kw):
    bar = HOCBF(ARM.system, ARM.obstacle_barrier((-1.0, 2.0), 0.1), [Linear(14.0), Linear(4.0)])
    u = BOUND[name]
    return FeasibilityGuaranteedFilter(
        ARM.system, EnergyBarrier(bar, 1.0, b_F_from=b_F_from), InputBounds([-u] * 3, [u] * 3),
        k_F0=1.85, compile="vm", **kw,
    )  # fmt: skip


@pytest.mark.parametrize(("name", "b_F_from"), sorted(MEASURED))
def test_counterexample_counts_per_b_F_source(name, b_F_from):
    flt = make(name, b_F_from)
    bad = fired = weak = 0
    for case in DATA[name]:
        res = flt.solve(0.0, np.array(case["x"]), np.zeros(3))
        bad += res.status is QPStatus.INFEASIBLE
        fired += bool(res.info["remark2"])
        weak += bool(res.info["weakened"])
        delta = np.atleast_1d(res.info["delta"])
        assert bool(res.info["weakened"]) == bool(np.any(delta[:-1] < 1))
    assert (bad, fired, weak) == MEASURED[name, b_F_from]


@pytest.mark.parametrize("name", sorted(BOUND))
def test_exact_gain_reports_that_no_k_exists_on_the_counterexamples(name):
    flt = make(name, "energy", k_F_method="exact")
    for case in DATA[name]:
        res = flt.solve(0.0, np.array(case["x"]), np.zeros(3))
        assert res.status is QPStatus.INFEASIBLE and res.info["k_F_rule"] == "no_feasible_k"


def test_bad_b_F_source_is_rejected():
    bar = HOCBF(ARM.system, ARM.obstacle_barrier((-1.0, 2.0), 0.1), [Linear(14.0), Linear(4.0)])
    with pytest.raises(ValueError, match="b_F_from"):
        EnergyBarrier(bar, 1.0, b_F_from="b_D")
