"""Certificates that an LP solver's drop tolerance cannot fool (issue 21, items 1-2).

The judge of every claim here is independent of hocbf's certificate code: the
documented measure restated (qp_cases.violation) and an LP of this file in a
column scale of its own."""

import math

import numpy as np
import pytest
from qp_cases import violation
from scipy.optimize import linprog

from hocbf.qp import PRIMAL_TOL, QP, QPStatus, certify_infeasible, residual, solve_qp
from hocbf.qp import verify as verify_module
from hocbf.qp.backends import RawFlag, RawResult
from hocbf.qp.certificate import farkas_bound
from hocbf.qp.verify import closest_least_violation, least_violation_bracket


def issue_qp() -> QP:
    """The reproducer of issue 21: HiGHS drops the 9e-10 entry (small_matrix_value 1e-9)
    and the old certificate called the QP infeasible."""
    inf = np.inf
    A = [[1, 0.5, 1, 0], [-0.3, -1, 0, 9e-10]]
    return QP.checked(np.eye(4), np.zeros(4), A, [-1, 10], [-2, -2, 0, 0], [2, 2, inf, inf])


def test_issue_reproducer_is_not_certified_infeasible():
    qp = issue_qp()
    assert residual(qp, np.array([0.0, 0.0, 0.0, 1.2e10])) == 0.0
    assert not certify_infeasible(qp)
    found = least_violation_bracket(qp)
    assert found.upper <= PRIMAL_TOL and violation(qp, found.point) <= PRIMAL_TOL
    assert solve_qp(qp).status is not QPStatus.INFEASIBLE


def test_issue_reproducer_is_solved_by_the_column_scaled_retry():
    qp = issue_qp()
    sol = solve_qp(qp)
    assert sol.status is QPStatus.OPTIMAL
    assert violation(qp, sol.u) <= PRIMAL_TOL


def judge_point(qp: QP) -> np.ndarray | None:
    """Least-violation LP with every column scaled by its 2-norm (not hocbf's scales)."""
    k, n = qp.A.shape
    rows = np.maximum(np.abs(qp.A).max(axis=1), 1e-12)
    A, c = qp.A / rows[:, None], qp.c / rows
    col = np.linalg.norm(A, axis=0)
    col = 1.0 / np.where(col > 0, col, 1.0)
    cost = np.r_[np.zeros(n), 1.0]
    A_ub = np.hstack((-A * col, -np.ones((k, 1))))
    bounds = [*zip(qp.lower / col, qp.upper / col, strict=True), (0.0, None)]
    res = linprog(cost, A_ub=A_ub, b_ub=-c, bounds=bounds, method="highs")
    return None if res.status != 0 else np.clip(res.x[:n] * col, qp.lower, qp.upper)


def tiny_column_case(rng) -> QP:
    """Rows whose only way out is a coefficient of 1e-14..1e-8 on an unbounded column."""
    n, k = int(rng.integers(2, 5)), int(rng.integers(2, 5))
    A = rng.standard_normal((k, n))
    c = rng.standard_normal(k) * 3
    j = int(rng.integers(n))
    A[:, j] = np.where(rng.random(k) < 0.6, 10.0 ** rng.uniform(-14, -8, k), 0.0)
    lower, upper = -rng.uniform(0.1, 2, n), rng.uniform(0.1, 2, n)
    lower[j], upper[j] = 0.0, np.inf
    return QP(np.eye(n), rng.standard_normal(n), A, c, lower, upper)


def test_no_false_infeasible_with_tiny_coefficients_on_unbounded_columns():
    rng = np.random.default_rng(21)
    certified = 0
    for _ in range(300):
        qp = tiny_column_case(rng)
        if certify_infeasible(qp):
            certified += 1
            u = judge_point(qp)
            assert u is None or violation(qp, u) > PRIMAL_TOL
    assert certified > 20  # the generator does make infeasible QPs


def test_farkas_bound_never_exceeds_a_points_violation():
    # any weights give a lower bound: no box point violates less than it
    rng = np.random.default_rng(5)
    for _ in range(300):
        qp = tiny_column_case(rng) if rng.random() < 0.5 else _finite_box_case(rng)
        y = rng.random(qp.k) * (rng.random(qp.k) < 0.7)
        bound = farkas_bound(qp.A, qp.c, qp.lower, qp.upper, y)
        for _ in range(20):
            lo = np.where(np.isfinite(qp.lower), qp.lower, -1e12)
            hi = np.where(np.isfinite(qp.upper), qp.upper, 1e12)
            u = rng.uniform(lo, hi)
            assert bound <= violation(qp, u) + 1e-12 * max(1.0, abs(bound))


def _finite_box_case(rng) -> QP:
    n, k = int(rng.integers(1, 4)), int(rng.integers(1, 5))
    A = rng.standard_normal((k, n)) * 10.0 ** rng.uniform(-8, 8, (k, 1))
    c = rng.standard_normal(k) * np.abs(A).max(axis=1) * 3
    return QP(np.eye(n), np.zeros(n), A, c, -np.ones(n), np.ones(n))


def test_exact_farkas_certifies_with_bounds_too_large_for_a_float_margin():
    # u >= 1.255 and -u >= 0.083 with lower = -1.2e29: 0.96 is proved exactly, though
    # the float round-off margin alone (1e-16 * 1e29) would prove nothing
    qp = QP(np.eye(1), np.zeros(1), np.array([[1.0], [-1.0], [1.0]]), np.array([1.255, 0.083, 0.0]),
            np.array([-1.2e29]), np.array([216.0]))  # fmt: skip
    assert certify_infeasible(qp)
    assert least_violation_bracket(qp).lower == pytest.approx(0.669, abs=1e-3)


def test_zero_rows_never_reach_highs():
    # a zero row is the constant 0 >= c in its own units (scale 1); scaled by a floor of
    # 1e-12 it was 1.4e9 (and HiGHS's "Model error" came from 3.6e23 after scaling twice)
    A = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, -0.25], [1.0, -0.25], [0.3, 1.0]])
    c = np.array([1.40625e-3, 1.40625e-3, -3.89, -1.285, -5.0])
    qp = QP(np.eye(2), np.zeros(2), A, c, -np.ones(2), np.ones(2))
    sol = solve_qp(qp)
    assert sol.status is QPStatus.INFEASIBLE
    assert sol.least_violation == pytest.approx(1.40625e-3)
    u, worst = closest_least_violation(qp)
    assert np.all(np.abs(u) <= 1) and worst == pytest.approx(1.40625e-3)


def test_a_zero_row_does_not_wipe_out_the_other_rows_in_the_fallback():
    # 0 >= 1e-3 and u0 >= 0.5: every input violates the zero row by 1e-3, so the fallback
    # relaxes u0 >= 0.5 by 1e-3 only (u0 = 0.499); at the zero row's old scale 1e-12 the
    # least violation was 1e9 and the relaxed row u0 >= 0.5 - 1e9 let u0 = 0
    qp = QP(np.eye(2), np.zeros(2), np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([1e-3, 0.5]),
            -np.ones(2), np.ones(2))  # fmt: skip
    assert solve_qp(qp).status is QPStatus.INFEASIBLE
    u, worst = closest_least_violation(qp)
    assert worst == pytest.approx(1e-3, abs=1e-8)  # the relaxation's margin 1e-9
    np.testing.assert_allclose(u, [0.499, 0.0], atol=1e-8)


def test_a_relaxed_point_outside_the_box_is_clipped_and_measured(monkeypatch):
    # DAQP's relaxed point may leave the box by more than 1e-9 at data of 1e8; that used
    # to raise VerificationError out of flt.solve (3 of 3,000 slack states)
    qp = QP(np.eye(2), np.zeros(2), np.array([[1.0, 1.0]]), np.array([3.0]),
            -np.ones(2), np.ones(2))  # fmt: skip
    out = RawResult(np.array([1.0 + 1e-6, 1.0 + 1e-6]), RawFlag.OPTIMAL, 1, "fake")
    monkeypatch.setattr(verify_module, "solve_daqp", lambda *a, **k: out)
    u, worst = closest_least_violation(qp)
    assert np.array_equal(u, [1.0, 1.0]) and worst == pytest.approx(1.0)


def test_certificate_undecided_is_failed_with_what_was_expected(monkeypatch):
    # HiGHS gives nothing: no point, no dual -> FAILED naming the bound it expected
    monkeypatch.setattr("hocbf.qp.certificate._lp", lambda *a: (None, None))
    qp = QP(np.eye(2), np.zeros(2), np.array([[1.0, 0], [0, 1.0], [-1.0, -1.0]]),
            np.array([0.5, 0.5, 0.5]), np.full(2, -np.inf), np.full(2, np.inf))  # fmt: skip
    sol = solve_qp(qp)
    assert sol.status is QPStatus.FAILED
    assert "expected a Farkas bound > PRIMAL_TOL" in sol.reason
    assert math.isinf(least_violation_bracket(qp).upper)
