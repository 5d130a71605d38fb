"""SafetyFilter.with_bounds: the same step on another box, its own settings."""

import numpy as np
import pytest

import hocbf
from hocbf.models import disc_obstacle, double_integrator

DI = double_integrator(2)
ALPHAS = [hocbf.Linear(2.0), hocbf.Linear(3.0)]
WIDE = hocbf.InputBounds([-1.5, -1.5], [1.5, 1.5])
TIGHT = hocbf.InputBounds([-0.4, -0.4], [0.4, 0.4])


def feasibility_filter(bounds):
    bar = hocbf.HOCBF(DI, disc_obstacle((1.0, 0.0), 0.4), ALPHAS, name="disc")
    return hocbf.FeasibilityGuaranteedFilter(DI, bar, bounds, k_F0=0.7, compile="vm")


def test_with_bounds_shares_the_step_and_solves_as_a_filter_built_on_that_box():
    wide = feasibility_filter(WIDE)
    tight = wide.with_bounds(TIGHT)
    fresh = feasibility_filter(TIGHT)
    assert tight.step is wide.step and tight.bounds is TIGHT and wide.bounds is WIDE
    rng = np.random.default_rng(3)
    for _ in range(200):
        x = np.concatenate([rng.uniform(-1, 0.4, 2), rng.uniform(-1, 1, 2)])
        u_nom = rng.uniform(-2, 2, 2)
        got, want = tight.solve(0.0, x, u_nom), fresh.solve(0.0, x, u_nom)
        assert got.status is want.status
        np.testing.assert_array_equal(got.u, want.u)
        assert got.info["k_F"] == want.info["k_F"]
        assert tight.b_F(0.0, x) == fresh.b_F(0.0, x)


def test_with_bounds_copies_live_settings_then_keeps_its_own():
    base = feasibility_filter(WIDE)
    base.k_F0 = 2.0
    other = base.with_bounds(TIGHT)
    assert other.k_F0 == 2.0 and other.settings == base.settings
    other.k_F0 = 5.0
    assert base.k_F0 == 2.0 and base.settings["k_F0/disc"] == 2.0
    assert other.settings["k_F0/disc"] == 5.0
    again = other.with_bounds(WIDE)  # a copy of a copy: settings still its own
    again.k_F0 = 0.1
    assert other.k_F0 == 5.0


def test_with_bounds_checks_the_box_and_refuses_combinators():
    flt = feasibility_filter(WIDE)
    with pytest.raises(hocbf.errors.DimensionError, match="3 entries"):
        flt.with_bounds(hocbf.InputBounds([-1.0] * 3, [1.0] * 3))
    with pytest.raises(TypeError, match="InputBounds"):
        flt.with_bounds(([-1, -1], [1, 1]))
    second = hocbf.HOCBF(DI, disc_obstacle((-1.0, 0.0), 0.4), ALPHAS, name="disc2")
    other = hocbf.FeasibilityGuaranteedFilter(DI, second, WIDE, compile="vm")
    type2 = hocbf.Type2Filter([flt, other], activation=[1.0, 1.0])
    with pytest.raises(TypeError, match="sub-filters"):
        type2.with_bounds(TIGHT)
