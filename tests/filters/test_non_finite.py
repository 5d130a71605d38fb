"""Non-finite data is never OPTIMAL (issue 11, item 1): FAILED naming the rows, or a clear
error where the input itself is invalid."""

import casadi as ca
import numpy as np
import pytest

import hocbf
from hocbf.errors import NonFiniteInputError
from hocbf.models import disc_obstacle, double_integrator
from hocbf.qp import QPStatus

DI = double_integrator(2)
BOX = hocbf.InputBounds([-1.0, -1.0], [1.0, 1.0])
DISC = hocbf.HOCBF(
    DI, disc_obstacle((1.0, 0.0), 0.3), [hocbf.Linear(2.0), hocbf.Linear(2.0)], "disc"
)
FILTERS = {
    "plain": hocbf.HOCBFFilter(DI, DISC, BOX, compile="vm"),
    "feasibility": hocbf.FeasibilityGuaranteedFilter(DI, DISC, BOX, compile="vm"),
    "slack": hocbf.SlackHOCBFFilter(DI, DISC, BOX, compile="vm"),
}


@pytest.mark.parametrize("name", sorted(FILTERS))
def test_a_nan_state_or_nominal_is_a_clear_error(name):
    flt = FILTERS[name]
    with pytest.raises(NonFiniteInputError, match="x must be finite"):
        flt.solve(0.0, [np.nan, 0.0, 0.0, 0.0], [0.0, 0.0])
    with pytest.raises(NonFiniteInputError, match="u_nom must be finite"):
        flt.solve(0.0, [0.0, 0.0, 0.0, 0.0], [np.inf, 0.0])


@pytest.mark.parametrize("name", sorted(FILTERS))
def test_an_overflowing_state_gives_failed_with_the_rows_named_and_a_bounded_input(name):
    res = FILTERS[name].solve(0.0, [1e200, 1e200, 1e200, 1e200], [0.5, 0.5])
    assert res.status is QPStatus.FAILED
    assert "non-finite" in res.info["solver_reason"] and "disc" in res.info["solver_reason"]
    assert np.all(np.abs(res.u) <= 1.0) and res.info["fallback"]


def test_an_invalid_obstacle_is_refused_at_construction():
    for bad in (np.nan, -0.1, 0.0):
        with pytest.raises(ValueError, match="radius"):
            disc_obstacle((0.0, 0.0), bad)
    with pytest.raises(ValueError, match="center"):
        disc_obstacle((np.nan, 0.0), 0.3)


def test_a_square_root_class_k_at_the_boundary_gives_failed_not_optimal():
    # alpha_1(s) = sqrt(|s|) sign(s) is not differentiable at b = 0: the row is inf/NaN there
    bar = hocbf.HOCBF(
        DI, disc_obstacle((0.0, 0.0), 0.5), [hocbf.Power(1.0, 0.5), hocbf.Linear(1.0)]
    )
    flt = hocbf.HOCBFFilter(DI, bar, BOX, compile="vm")
    res = flt.solve(0.0, [0.5, 0.0, 0.0, 0.0], [0.0, 0.0])  # b = 0.25 - 0.25 = 0
    assert res.status is QPStatus.FAILED


def test_a_nan_activation_edge_is_failed_not_an_unfiltered_nominal():
    filters = [hocbf.FeasibilityGuaranteedFilter(DI, DISC, BOX, compile="vm")]
    flt = hocbf.Type2Filter(filters, activation=[lambda x: ca.sqrt(x[2])])  # NaN for v_x < 0
    res = flt.solve(0.0, [0.0, 0.0, -1.0, 0.0], [0.3, 0.3])
    assert res.status is QPStatus.FAILED
    assert res.info["fallback"]
    ok = flt.solve(0.0, [0.0, 0.0, 1.0, 0.0], [0.3, 0.3])
    assert ok.status is not QPStatus.FAILED
