"""Type2Filter: nominal outside every A_i, one barrier's QP inside, overlaps reported."""

import numpy as np
import pytest

from hocbf import (
    HOCBF,
    FeasibilityGuaranteedFilter,
    InputBounds,
    Linear,
    QPStatus,
    Type2Filter,
)
from hocbf.models import disc_obstacle, double_integrator

SYSTEM = double_integrator(2)
BOUNDS = InputBounds([-2.0, -2.0], [2.0, 2.0])
DISCS = [((1.0, 0.0), 0.3), ((1.6, 0.0), 0.3)]  # 0.3 m gap between their edges
FILTERS = [
    FeasibilityGuaranteedFilter(
        SYSTEM, HOCBF(SYSTEM, disc_obstacle(c, r), [Linear(2.0), Linear(2.0)], f"disc{i}"), BOUNDS
    )
    for i, (c, r) in enumerate(DISCS)
]


def test_outside_every_set_returns_nominal():
    flt = Type2Filter(FILTERS, activation=[0.2, 0.2])
    res = flt.solve(0.0, np.array([-1.0, 0.0, 1.0, 0.0]), [0.3, -0.1])
    assert res.status is QPStatus.NOT_ACTIVE
    np.testing.assert_array_equal(res.u, [0.3, -0.1])
    assert not res.info["u_nom_clipped"]


def test_nominal_outside_the_box_is_saturated_and_says_so():
    flt = Type2Filter(FILTERS, activation=[0.2, 0.2])
    res = flt.solve(0.0, np.array([-1.0, 0.0, 0.0, 0.0]), [3.0, 0.0])
    np.testing.assert_array_equal(res.u, [2.0, 0.0])
    assert res.info["u_nom_clipped"]


def test_inside_one_set_solves_that_barriers_qp():
    flt = Type2Filter(FILTERS, activation=[0.2, 0.2])
    x = np.array([0.6, 0.0, 1.0, 0.0])  # b_0 = 0.16 - 0.09 = 0.07 <= 0.2, b_1 = 0.91
    res = flt.solve(0.0, x, [0.0, 0.0])
    assert res.info["active_index"] == 0
    assert res.status is QPStatus.OPTIMAL
    np.testing.assert_array_equal(res.info["active_mask"], [True, False])
    direct = FILTERS[0].solve(0.0, x, [0.0, 0.0])
    np.testing.assert_allclose(res.u, direct.u)


def test_overlap_is_detected_and_reported():
    flt = Type2Filter(FILTERS, activation=[0.5, 0.5])
    x = np.array([1.3, 0.1, 0.0, 0.0])  # b_0 = b_1 = 0.1 - 0.09 = 0.01: in both A_i
    res = flt.solve(0.0, x, [0.0, 0.0])
    assert res.status is QPStatus.OVERLAP
    np.testing.assert_array_equal(res.info["active_mask"], [True, True])
    assert res.info["qp_status"] in {QPStatus.OPTIMAL, QPStatus.INFEASIBLE, QPStatus.FAILED}
    assert np.all(np.abs(res.u) <= 2.0)


def test_state_dependent_activation_edge():
    speed = lambda x: 0.5 * (x[2] ** 2 + x[3] ** 2)  # noqa: E731  kinetic energy per unit mass
    flt = Type2Filter(FILTERS, activation=[speed, speed])
    near = np.array([0.6, 0.0, 0.0, 0.0])  # b_0 = 0.07 > 0 = a_0 at rest: not active
    assert flt.solve(0.0, near, [0.0, 0.0]).status is QPStatus.NOT_ACTIVE
    moving = near + np.array([0, 0, 1.0, 0])  # a_0 = 0.5 >= 0.07
    assert flt.solve(0.0, moving, [0.0, 0.0]).info["active_index"] == 0


def test_bad_activation_rejected():
    with pytest.raises(ValueError, match="one entry per filter"):
        Type2Filter(FILTERS, activation=[0.1])
    with pytest.raises(ValueError, match=r"activation\[1\] must be a float >= 0"):
        Type2Filter(FILTERS, activation=[0.1, -1.0])
