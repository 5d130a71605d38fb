"""HOCBFFilter: verified optimal inputs, certified infeasibility, fallback and raise policy."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hocbf import (
    HOCBF,
    DimensionError,
    HOCBFFilter,
    InfeasibleQPError,
    InputBounds,
    Linear,
    QPStatus,
)
from hocbf.models.double_integrator import disc_obstacle, double_integrator
from hocbf.qp import PRIMAL_TOL

SYSTEM = double_integrator(2)
DISCS = [((1.0, 0.0), 0.4), ((-0.5, 1.2), 0.3)]
BARRIERS = [HOCBF(SYSTEM, disc_obstacle(c, r), [Linear(2.0), Linear(3.0)]) for c, r in DISCS]
BOUNDS = InputBounds([-2.0, -2.0], [2.0, 2.0])
FILTER = HOCBFFilter(SYSTEM, BARRIERS, BOUNDS)

coords = st.floats(-3.0, 3.0)
vectors = st.lists(coords, min_size=2, max_size=2).map(np.array)


@settings(max_examples=200, deadline=None)
@given(p=vectors, v=vectors, u_nom=vectors)
def test_filtered_input_satisfies_every_row_and_the_box(p, v, u_nom):
    x = np.concatenate([p, v])
    res = FILTER.solve(0.0, x, u_nom)
    assert np.all(res.u >= -2.0) and np.all(res.u <= 2.0)
    if res.status is QPStatus.OPTIMAL:
        for bar in BARRIERS:
            a, c = bar.constraint(x)
            assert a @ res.u >= c - PRIMAL_TOL * max(1.0, np.abs(a).max())
    else:
        assert res.status is QPStatus.INFEASIBLE and res.info["fallback"]
        assert res.info["worst_violation"] > 0


def test_inactive_barrier_leaves_nominal_untouched():
    x = np.array([3.0, 3.0, 0.0, 0.0])  # far from both discs, at rest
    res = FILTER.solve(0.0, x, [0.5, -0.3])
    assert res.status is QPStatus.OPTIMAL
    np.testing.assert_allclose(res.u, [0.5, -0.3], atol=1e-9)


def test_single_active_row_gives_the_closed_form_projection():
    # With no bound active the answer is u_nom projected onto the half-space a.u >= c.
    flt = HOCBFFilter(SYSTEM, BARRIERS[0], InputBounds([-50.0] * 2, [50.0] * 2))
    x = np.array([0.0, 0.05, 1.0, 0.0])  # heading at the first disc
    u_nom = np.zeros(2)
    a, c = BARRIERS[0].constraint(x)
    assert a @ u_nom < c
    expected = u_nom + (c - a @ u_nom) / (a @ a) * a
    np.testing.assert_allclose(flt.solve(0.0, x, u_nom).u, expected, atol=1e-8)


def infeasible_state():
    # moving fast straight at the disc, too close to brake with |u| <= 2
    return np.array([0.3, 0.0, 1.75, 0.0])


def test_certified_infeasible_returns_least_violating_input_in_bounds():
    flt = HOCBFFilter(SYSTEM, BARRIERS[0], BOUNDS)
    res = flt.solve(0.0, infeasible_state(), [0.0, 0.0])
    assert res.status is QPStatus.INFEASIBLE
    assert res.info["fallback"] is True
    # the best the box can do for a = 2 d (d = p - c = (-0.7, 0)) is full braking u = (-2, ?)
    assert res.u[0] == pytest.approx(-2.0, abs=1e-7)
    assert np.all(np.abs(res.u) <= 2.0)


def test_raise_policy_raises_with_the_qp():
    flt = HOCBFFilter(SYSTEM, BARRIERS[0], BOUNDS, on_infeasible="raise")
    with pytest.raises(InfeasibleQPError) as err:
        flt.solve(0.0, infeasible_state(), [0.0, 0.0])
    assert err.value.qp.A.shape == (1, 2)


def test_bad_policy_and_shapes_are_clear_errors():
    with pytest.raises(ValueError, match="on_infeasible must be one of"):
        HOCBFFilter(SYSTEM, BARRIERS, BOUNDS, on_infeasible="ignore")
    with pytest.raises(DimensionError, match="bounds have 3 entries"):
        HOCBFFilter(SYSTEM, BARRIERS, InputBounds([-1.0] * 3, [1.0] * 3))
    with pytest.raises(DimensionError, match=r"u_nom must have shape \(2,\)"):
        FILTER.solve(0.0, np.zeros(4), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="another system"):
        HOCBFFilter(double_integrator(2), BARRIERS, BOUNDS)
