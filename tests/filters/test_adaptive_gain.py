"""The closed-form k_F of QP (22) against a brute-force 1-D search over k_F."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hocbf.filters.adaptive_gain import K_F_RULES, adaptive_k_F_expr

_SYM = [ca.SX.sym(n, k) for n, k in [("k0", 1), ("aF", 1), ("drift", 1), ("Lg", 3), ("a", 3)]]
_SYM += [ca.SX.sym("R"), ca.SX.sym("lo", 3), ca.SX.sym("hi", 3)]
_GAIN = ca.Function("k_F", _SYM, list(adaptive_k_F_expr(*_SYM)))


class _Gain:
    def __init__(self, k, rule, index):
        self.k_F, self.rule, self.index = float(k), K_F_RULES[int(rule)], int(index)


def adaptive_k_F(*args):
    """The library's symbolic QP (22), evaluated."""
    return _Gain(*_GAIN(*args))


# entries are O(1) or exactly zero: round-off-sized entries count as zero (ZERO_TOL)
entry = st.floats(-3, 3).map(lambda v: 0.0 if abs(v) < 1e-3 else v)
vec3 = st.lists(entry, min_size=3, max_size=3).map(np.array)


def literal_constraints(k, k0, aF, drift, LgbF, a, R, lo, hi):
    """Every constraint of QP (22) as printed, at gain k (True where satisfied)."""
    ok = k >= 0
    for i in range(len(a)):
        if np.sign(LgbF[i]) * np.sign(a[i]) != 0:  # the index set of (22), free of underflow
            factor = 1 - np.sign(LgbF[i]) * np.sign(a[i])
            ok &= factor * (k * aF + drift - LgbF[i] * R / a[i]) >= -1e-9
    box = np.minimum(-LgbF * lo, -LgbF * hi).sum()
    ok &= k * aF + drift - box >= -1e-9
    return ok


@settings(max_examples=300, deadline=None)
@given(
    k0=st.floats(0, 5),
    aF=st.floats(0.05, 3),
    drift=st.floats(-5, 5),
    LgbF=vec3,
    a=vec3,
    R=st.floats(-5, 5),
)
def test_closed_form_equals_brute_force_search(k0, aF, drift, LgbF, a, R):
    lo, hi = -np.array([1.0, 2.0, 0.5]), np.array([1.0, 2.0, 0.5])
    got = adaptive_k_F(k0, aF, drift, LgbF, a, R, lo, hi)
    assert got.k_F >= 0
    grid = np.linspace(0, 2 * max(got.k_F, k0) + 1, 400001)
    feasible = grid[literal_constraints(grid, k0, aF, drift, LgbF, a, R, lo, hi)]
    brute = feasible[np.argmin(np.abs(feasible - k0))]
    assert got.k_F == pytest.approx(brute, abs=2 * (grid[1] - grid[0]) + 1e-9)


def test_reference_kept_when_no_constraint_binds():
    got = adaptive_k_F(1.85, 1.0, 10.0, np.zeros(3), np.ones(3), 1.0, -np.ones(3), np.ones(3))
    assert (got.k_F, got.rule) == (1.85, "reference")


def test_box_rule_reported_when_it_binds():
    # drift = -4, L_g b_F = (1, 0, 0), |u| <= 1: box term min(1, -1) = -1, so 2 k_F - 4 + 1 >= 0
    got = adaptive_k_F(
        1.0, 2.0, -4.0, np.array([1.0, 0, 0]), np.zeros(3), 0.0, -np.ones(3), np.ones(3)
    )
    assert got.rule == "box" and got.k_F == pytest.approx(1.5)


def test_sign_conflict_rule_names_the_input():
    got = adaptive_k_F(
        0.0,
        1.0,
        0.0,
        np.array([0, -2.0, 0]),
        np.array([0, 1.0, 0]),
        -3.0,
        -10 * np.ones(3),
        10 * np.ones(3),
    )
    # k >= LgbF_1 R / a_1 - drift = (-2)(-3)/1 = 6 ; box term = min(20, -20) = -20 -> no bind
    assert (got.rule, got.index) == ("sign_conflict", 1) and got.k_F == pytest.approx(6.0)
