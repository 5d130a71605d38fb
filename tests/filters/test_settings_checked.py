"""Filter settings are checked at construction with errors naming them (issue 11, items
2-4 on the filters' side), and relative degrees are judged at the expression's scale."""

import casadi as ca
import numpy as np
import pytest

import hocbf
from hocbf.errors import HocbfError
from hocbf.models import disc_obstacle, double_integrator

DI = double_integrator(2)
BOX = hocbf.InputBounds([-1.0, -1.0], [1.0, 1.0])
DISC = hocbf.HOCBF(DI, disc_obstacle((1.0, 0.0), 0.3), [hocbf.Linear(2.0), hocbf.Linear(2.0)])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"b_F_tol": float("nan")}, "b_F_tol"),
        ({"adapt_k_F": "no"}, "adapt_k_F"),
        ({"k_F0": None}, "k_F0"),
        ({"k_F0": float("inf")}, "k_F0"),
        ({"alpha_F": 2.0}, "alpha_F"),
        ({"alpha_F": lambda s: -s}, "alpha_F"),
        ({"weight": np.array([[1.0, 2.0], [2.0, 1.0]])}, "positive definite"),
        ({"weight": np.eye(3)}, r"weight must have shape \(2, 2\)"),
        ({"solver": "gurobi"}, "unknown solver"),
        ({"on_infeasible": "ignore"}, "on_infeasible"),
    ],
)
def test_bad_feasibility_filter_settings_are_named(kwargs, match):
    with pytest.raises((HocbfError, TypeError, ValueError), match=match):
        hocbf.FeasibilityGuaranteedFilter(DI, DISC, BOX, **kwargs)


def test_bad_barriers_and_class_k_functions_are_named():
    with pytest.raises(TypeError, match="system must be a ControlAffineSystem"):
        hocbf.HOCBF(None, lambda x: x[0], [hocbf.Linear(1.0)])
    with pytest.raises((HocbfError, ValueError), match="alphas"):
        hocbf.HOCBF(DI, disc_obstacle((1.0, 0.0), 0.3), [lambda s: -s, hocbf.Linear(1.0)])
    with pytest.raises(TypeError, match="HOCBFFilter"):
        hocbf.HOCBFFilter(DI, ["not a barrier"], BOX)


def test_names_with_spaces_simply_work():
    bar = hocbf.HOCBF(DI, disc_obstacle((1.0, 0.0), 0.3), [hocbf.Linear(2.0)] * 2, "my disc")
    flt = hocbf.FeasibilityGuaranteedFilter(DI, bar, BOX, compile="vm")
    assert flt.solve(0.0, [0.0, 0.0, 0.5, 0.0], [0.2, 0.0]).status is hocbf.QPStatus.OPTIMAL


def test_relative_degree_is_judged_at_the_expressions_scale():
    # a tiny-scaled disc is still relative degree 2, not "the input never appears"
    tiny = hocbf.HOCBF(
        DI,
        lambda x: 1e-11 * ((x[0] - 1) ** 2 + x[1] ** 2 - 0.09),
        [hocbf.Linear(1.0), hocbf.Linear(1.0)],
    )
    assert tiny.relative_degree == 2
    # a tiny velocity term makes the input appear at once: relative degree 1
    mixed = hocbf.HOCBF(DI, lambda x: x[0] + 1e-11 * x[2], [hocbf.Linear(1.0)])
    assert mixed.relative_degree == 1
    # sin^2 + cos^2 - 1 in g is still zero (round-off of terms of size 1)
    sys = hocbf.ControlAffineSystem(
        lambda x: ca.vertcat(x[1], 0),
        lambda x: ca.vertcat(ca.sin(x[1]) ** 2 + ca.cos(x[1]) ** 2 - 1, 1),
        2,
        1,
    )
    assert hocbf.HOCBF(sys, lambda x: x[0], [hocbf.Linear(1.0)] * 2).relative_degree == 2
