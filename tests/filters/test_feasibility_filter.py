"""FeasibilityGuaranteedFilter: verified rows, k_F >= 0 everywhere, Remark 2 firing."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hocbf import (
    HOCBF,
    BoundsError,
    FeasibilityGuaranteedFilter,
    InputBounds,
    Linear,
    QPStatus,
)
from hocbf.models import disc_obstacle, double_integrator
from hocbf.qp import PRIMAL_TOL

SYSTEM = double_integrator(2)
BARRIER = HOCBF(SYSTEM, disc_obstacle((1.0, 0.0), 0.4), [Linear(2.0), Linear(3.0)])
FILTER = FeasibilityGuaranteedFilter(SYSTEM, BARRIER, InputBounds([-2, -2], [2, 2]), k_F0=1.0)
vec = st.lists(st.floats(-3, 3), min_size=2, max_size=2).map(np.array)


@settings(max_examples=200, deadline=None)
@given(p=vec, v=vec, u_nom=vec)
def test_k_F_nonnegative_and_rows_hold(p, v, u_nom):
    x = np.concatenate([p, v])
    res = FILTER.solve(0.0, x, u_nom)
    assert res.info["k_F"] >= 0
    assert np.all(np.abs(res.u) <= 2.0)
    if res.status is QPStatus.OPTIMAL:
        qp = FILTER.build_qp(0.0, x, u_nom)
        slack = qp.A @ res.u - qp.c
        assert np.all(slack >= -PRIMAL_TOL * np.maximum(1, np.abs(qp.A).max(axis=1)))


def test_info_reports_gain_and_feasibility_value():
    x = np.array([0.2, 0.1, 1.0, 0.0])
    res = FILTER.solve(0.0, x, [0.0, 0.0])
    assert res.info["b_F"] == pytest.approx(FILTER.b_F(0.0, x))
    assert res.info["k_F_rule"] in {"reference", "nonnegative", "sign_conflict", "box"}
    assert res.info["remark2"] is False


def test_remark2_fires_at_b_F_zero_and_restores_it():
    # 1-D wall b = 1 - p: b_F = -(k1 + k2) v + k1 k2 (1 - p) + U; pick v with b_F = 0
    sys = double_integrator(1)
    k1, k2, U, p = 4.0, 1.0, 0.1, 0.5
    bar = HOCBF(sys, lambda x: 1 - x[0], [Linear(k1), Linear(k2)])
    flt = FeasibilityGuaranteedFilter(sys, bar, InputBounds([-U], [U]))
    v = (k1 * k2 * (1 - p) + U) / (k1 + k2)
    x = np.array([p, v])
    assert flt.b_F(0.0, x) == pytest.approx(0.0, abs=1e-12)
    res = flt.solve(0.0, x, [0.0])
    assert res.info["remark2"] is True
    psi1 = -v + k1 * (1 - p)
    assert psi1 > 0  # so eq. (30) with delta_2 = 2 raises b_F by k2 * psi1
    np.testing.assert_allclose(res.info["delta"], [1.0, 2.0])
    assert res.info["b_F"] == pytest.approx(k2 * psi1, rel=1e-9)


def test_infinite_bounds_rejected():
    with pytest.raises(BoundsError, match="finite"):
        FeasibilityGuaranteedFilter(SYSTEM, BARRIER, InputBounds([-np.inf] * 2, [np.inf] * 2))


def test_negative_reference_gain_rejected():
    with pytest.raises(ValueError, match="k_F0"):
        FeasibilityGuaranteedFilter(SYSTEM, BARRIER, InputBounds([-2, -2], [2, 2]), k_F0=-1)
