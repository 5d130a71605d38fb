"""hocbf.qp.measure's symbolic least violation against qp.verify's NumPy closed forms and
an independent HiGHS LP (scipy's linprog), on random rows at unit inf-norm: zero rows,
switched-off rows (0 z >= -inf), near-parallel rows, and the relaxed rows it hands DAQP."""

import functools

import numpy as np
import pytest
from scipy.optimize import linprog

from hocbf.qp import PRIMAL_TOL, QP
from hocbf.qp.measure import least_violation_function
from hocbf.qp.problem import row_scales
from hocbf.qp.verify import min_worst_violation


def highs_least_violation(A, c, lower, upper):
    """min s s.t. A_i z / s_i + s >= c_i / s_i, lower <= z <= upper, s >= 0 (HiGHS)."""
    n, k = A.shape[1], A.shape[0]
    if k == 0:
        return 0.0
    scale = row_scales(A)
    cost = np.r_[np.zeros(n), 1.0]
    A_ub = np.hstack((-A / scale[:, None], -np.ones((k, 1))))
    bounds = [*zip(lower, upper, strict=True), (0.0, None)]
    res = linprog(cost, A_ub=A_ub, b_ub=-c / scale, bounds=bounds, method="highs")
    assert res.status == 0
    return float(res.fun)


def random_case(rng, n, k, kind):
    A = rng.normal(size=(k, n))
    if kind == "near_parallel" and k == 2:
        A[1] = A[0] + 1e-9 * rng.normal(size=n)
    c = rng.normal(size=k) * rng.choice([0.1, 1.0, 5.0])
    A = A / np.abs(A).max(axis=1, keepdims=True)  # the step's rows: unit inf-norm
    if kind == "zero_row":
        # a zero row keeps its units: c of either sign, above HiGHS's tolerance 1e-7
        A[-1], c[-1] = 0.0, rng.normal() * 1e-3
    lower, upper = -rng.uniform(0.1, 2.0, n), rng.uniform(0.1, 2.0, n)
    return A, c, lower, upper


lv_function = functools.cache(least_violation_function)


def evaluate(A, c, lower, upper, off=()):
    n, k = A.shape[1], A.shape[0]
    A, c = A.copy(), c.copy()
    for i in off:  # switched off as the Type-2 step states it
        A[i], c[i] = 0.0, -np.inf
    fn = lv_function(n, k)
    out = fn(A.T, np.r_[lower, c], np.r_[upper, np.full(k, np.inf)])
    return [np.asarray(v, dtype=float).ravel() for v in out], A, c


@pytest.mark.parametrize("k", [1, 2])
@pytest.mark.parametrize("kind", ["plain", "near_parallel", "zero_row", "switched_off"])
def test_least_violation_matches_numpy_closed_form_and_highs(k, kind):
    rng = np.random.default_rng(100 * k + len(kind))
    for _ in range(150):
        n = int(rng.integers(1, 5))
        A, c, lower, upper = random_case(rng, n, k, kind)
        off = (k - 1,) if kind == "switched_off" else ()
        (s_lv, certified, _, _), A, c = evaluate(A, c, lower, upper, off)
        qp = QP(np.eye(n), np.zeros(n), A, c, lower, upper)
        ref = min_worst_violation(qp)  # drops the switched-off rows itself
        # round-off of the scaled data, nothing more
        keep = ~(np.isneginf(c) & (A == 0).all(axis=1))
        size = float(np.max(np.abs(c[keep] / row_scales(A[keep])), initial=1.0))
        assert s_lv[0] == pytest.approx(ref, rel=1e-12, abs=1e-14 * size)
        lp = highs_least_violation(A[keep], c[keep], lower, upper)
        assert s_lv[0] == pytest.approx(lp, rel=1e-7, abs=1e-9 * size)
        assert certified[0] == float(s_lv[0] > PRIMAL_TOL)


def test_relaxed_rows_are_closest_least_violation_s():
    rng = np.random.default_rng(7)
    for _ in range(50):
        A, c, lower, upper = random_case(rng, 3, 2, "plain")
        (s_lv, _, At_unit, blower), _, _ = evaluate(A, c, lower, upper)
        s = s_lv[0]
        scale = row_scales(A)
        want = (c - (s + 1e-9 * (1.0 + s)) * scale) / scale
        np.testing.assert_array_equal(blower[3:], want)
        np.testing.assert_array_equal(blower[:3], lower)
        np.testing.assert_array_equal(At_unit.reshape(3, 2), A.T / scale)


def test_infinite_box_is_not_a_closed_form():
    (_, certified, _, _), _, _ = evaluate(
        np.array([[1.0, 0.0]]), np.array([10.0]), np.array([-1.0, -np.inf]), np.ones(2)
    )
    assert certified[0] == 0.0


def test_two_switched_off_rows_violate_nothing():
    (s_lv, certified, _, _), _, _ = evaluate(
        np.ones((2, 2)), np.ones(2), -np.ones(2), np.ones(2), off=(0, 1)
    )
    assert s_lv[0] == 0.0 and certified[0] == 0.0
