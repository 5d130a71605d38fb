"""Verification: residuals, lying backends, infeasibility certificates, least violation."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hocbf.errors import DimensionError
from hocbf.qp import (
    PRIMAL_TOL,
    QP,
    QPStatus,
    certify_infeasible,
    closest_least_violation,
    least_violation,
    residual,
    solve_qp,
)
from hocbf.qp.backends import RawFlag, RawResult
from hocbf.qp.solve import verify
from hocbf.qp.verify import ROW_NORM_FLOOR

# --- residual --------------------------------------------------------------------------


def _unit_box_qp(A, c):
    A = np.atleast_2d(np.array(A, dtype=float))
    n = A.shape[1]
    return QP.checked(np.eye(n), np.zeros(n), A, c, -np.ones(n), np.ones(n))


def test_residual_is_zero_for_a_point_satisfying_everything():
    qp = _unit_box_qp([[1.0, 1.0]], [0.0])
    assert residual(qp, np.array([0.5, 0.5])) == 0.0


def test_residual_scales_a_row_by_its_largest_coefficient():
    # 4 u1 >= 4 at u = 0: raw gap 4, scale max(1, 4) = 4, so the residual is 1.
    qp = QP.checked(np.eye(2), np.zeros(2), [[4.0, -2.0]], [4.0], [-9, -9], [9, 9])
    assert residual(qp, np.zeros(2)) == pytest.approx(1.0)


def test_residual_scales_rows_with_small_coefficients_up():
    # 0.1 u1 >= 0.5 at u = 0: the row's half-space u1 >= 5 is 5 away, not 0.5.
    qp = QP.checked(np.eye(1), np.zeros(1), [[0.1]], [0.5], [-9.0], [9.0])
    assert residual(qp, np.zeros(1)) == pytest.approx(5.0)


def test_residual_of_a_zero_row_is_its_constant_in_its_own_units():
    # 0 u >= c is judged as it stands (scale 1, like a box side): 1e-15 passes, 2e-6 not;
    # a row just below the floor too, a row at the floor is divided by its norm
    for a, c, want in ((0.0, 1e-15, 1e-15), (0.0, 2e-6, 2e-6), (0.5 * ROW_NORM_FLOOR, 1e-9, 1e-9),
                       (ROW_NORM_FLOOR, 1e-15, 1e-3)):  # fmt: skip
        qp = QP.checked(np.eye(1), np.zeros(1), [[a]], [c], [-9.0], [9.0])
        assert residual(qp, np.zeros(1)) == pytest.approx(want, rel=1e-12)


def test_residual_counts_box_violation_unscaled():
    qp = _unit_box_qp([[0.0, 0.0]], [0.0])
    assert residual(qp, np.array([1.25, -1.5])) == pytest.approx(0.5)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_residual_of_non_finite_point_is_infinite(bad):
    qp = QP.checked(np.eye(2), np.zeros(2))
    assert residual(qp, np.array([0.0, bad])) == math.inf


def test_residual_of_wrong_length_point_raises_dimension_error():
    with pytest.raises(DimensionError, match=r"u must have shape \(n,\) = \(2,\), got \(3,\)"):
        residual(QP.checked(np.eye(2), np.zeros(2)), np.zeros(3))


# --- solve_qp does not trust the backend ------------------------------------------------


@pytest.fixture
def feasible_qp():
    # Optimum (0.5, 0.5), feasible set non-empty.
    return QP.checked(
        np.eye(2), [0.0, 0.0], [[1.0, 1.0]], [1.0], [-1, -1], [1, 1], row_names=("cbf",)
    )


def _fake(result):
    return lambda qp: result


def test_claimed_optimum_that_violates_a_row_is_failed(feasible_qp):
    lie = RawResult(np.array([0.0, 0.0]), RawFlag.OPTIMAL, 1, "fake: optimal")
    sol = verify(feasible_qp, lie, "daqp", retry=False)
    assert sol.status is QPStatus.FAILED
    assert sol.residual == pytest.approx(1.0)
    assert "violates row 0 ('cbf') by 1.000e+00 (scaled) > PRIMAL_TOL" in sol.reason


def test_claimed_optimum_outside_the_box_is_failed(feasible_qp):
    lie = RawResult(np.array([2.0, 0.5]), RawFlag.OPTIMAL, 1, "fake: optimal")
    sol = verify(feasible_qp, lie, "daqp", retry=False)
    assert (sol.status, sol.residual) == (QPStatus.FAILED, pytest.approx(1.0))
    assert "violates the upper bound of u[0] by 1.000e+00" in sol.reason


def test_claimed_optimum_with_nan_is_failed(feasible_qp):
    lie = RawResult(np.array([np.nan, 1.0]), RawFlag.OPTIMAL, 1, "fake: optimal")
    sol = verify(feasible_qp, lie, "daqp", retry=False)
    assert (sol.status, sol.residual) == (QPStatus.FAILED, math.inf)


def test_claimed_infeasibility_of_a_feasible_problem_is_failed(feasible_qp):
    lie = RawResult(None, RawFlag.INFEASIBLE, 1, "fake: infeasible")
    sol = verify(feasible_qp, lie, "daqp", retry=False)
    assert sol.status is QPStatus.FAILED
    assert "the certificate disagrees" in sol.reason


def test_backend_error_is_failed_with_the_backend_message(feasible_qp):
    err = RawResult(None, RawFlag.ERROR, 10_000, "fake exitflag -4: iteration limit")
    sol = verify(feasible_qp, err, "daqp", retry=False)
    assert (sol.status, sol.u) == (QPStatus.FAILED, None)
    assert sol.reason == "backend failed: fake exitflag -4: iteration limit"


@pytest.mark.parametrize(
    "raw",
    [
        RawResult(np.array([0.0, 0.0]), RawFlag.OPTIMAL, 1, "fake: optimal"),
        RawResult(np.array([np.nan, 1.0]), RawFlag.OPTIMAL, 1, "fake: optimal"),
        RawResult(None, RawFlag.INFEASIBLE, 1, "fake: infeasible"),
        RawResult(None, RawFlag.ERROR, 10_000, "fake exitflag -4: iteration limit"),
    ],
)
def test_a_rejected_daqp_claim_is_replaced_only_by_a_verified_optimum(feasible_qp, raw):
    # verify's retry solves again itself; what it returns is checked here independently
    sol = verify(feasible_qp, raw, "daqp")
    assert sol.status is QPStatus.OPTIMAL
    assert np.isfinite(sol.u).all() and residual(feasible_qp, sol.u) <= PRIMAL_TOL
    assert sol.u == pytest.approx(solve_qp(feasible_qp, "daqp").u, abs=1e-6)
    # another solver's claim is judged alone
    assert verify(feasible_qp, raw, "quadprog").status is QPStatus.FAILED


# --- certify_infeasible ----------------------------------------------------------------


def test_no_rows_is_never_infeasible():
    assert not certify_infeasible(QP.checked(np.eye(2), np.zeros(2), lower=[0, 0], upper=[0, 0]))


def test_one_row_out_of_reach_of_the_box_is_infeasible():
    # max of u1 - 2 u2 over [-1, 1]^2 is 3 < 3.5.
    assert certify_infeasible(_unit_box_qp([[1.0, -2.0]], [3.5]))


def test_one_row_reachable_through_an_infinite_bound_is_feasible():
    qp = QP.checked(np.eye(2), np.zeros(2), [[0.0, -1.0]], [100.0], [-1, -np.inf], [1, 1])
    assert not certify_infeasible(qp)


def test_two_contradicting_rows_are_infeasible_by_lp():
    # u1 >= 0.5 and u1 <= 0.25 (as -u1 >= -0.25): each feasible alone.
    assert certify_infeasible(_unit_box_qp([[1.0, 0.0], [-1.0, 0.0]], [0.5, -0.25]))


def test_three_rows_with_a_common_point_are_feasible_by_lp():
    # (0.5, 0.5) satisfies u1 >= 0.5, u2 >= 0.5, -u1 - u2 >= -1.
    assert not certify_infeasible(
        _unit_box_qp([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]], [0.5, 0.5, -1.0])
    )


def test_three_rows_pairwise_feasible_but_jointly_infeasible_are_infeasible_by_lp():
    # u1 >= 0.6, u2 >= 0.6, u1 + u2 <= 1: every pair is satisfiable, all three are not.
    assert certify_infeasible(
        _unit_box_qp([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]], [0.6, 0.6, -1.0])
    )


coeff = st.floats(-10, 10, allow_nan=False).map(lambda x: round(x, 3))
bound = st.floats(0, 5, allow_nan=False)


@st.composite
def one_row_qps(draw, finite_box):
    n = draw(st.integers(1, 4))
    a = [draw(coeff) for _ in range(n)]
    c = draw(st.floats(-60, 60, allow_nan=False))
    lower = [-draw(bound) for _ in range(n)]
    upper = [draw(bound) for _ in range(n)]
    if not finite_box:
        lower = [x if draw(st.booleans()) else -np.inf for x in lower]
        upper = [x if draw(st.booleans()) else np.inf for x in upper]
    return QP.checked(np.eye(n), np.zeros(n), [a], [c], lower, upper)


@settings(max_examples=200, deadline=None)
@given(one_row_qps(finite_box=False))
def test_one_row_closed_form_certificate_agrees_with_the_lp(qp):
    # certify_infeasible uses the closed form for one row; least_violation is the LP.
    s_star = least_violation(qp)[1]
    assume(abs(s_star - PRIMAL_TOL) > 1e-8)
    assert certify_infeasible(qp) == (s_star > PRIMAL_TOL)


@settings(max_examples=100, deadline=None)
@given(one_row_qps(finite_box=True))
def test_lp_least_violation_of_one_row_matches_vertex_enumeration(qp):
    # A linear function peaks at a vertex of the box: enumerate all 2^n of them.
    vertices = itertools.product(*zip(qp.lower, qp.upper, strict=True))
    best = max(float(qp.A[0] @ np.array(v)) for v in vertices)
    norm = np.abs(qp.A[0]).max()
    expected = max(0.0, (qp.c[0] - best) / (norm if norm >= ROW_NORM_FLOOR else 1.0))
    assert least_violation(qp)[1] == pytest.approx(expected, abs=1e-8)


# --- least_violation and closest_least_violation ---------------------------------------


def _one_d(a, c, lower, upper):
    """1-variable QP with rows a_i u >= c_i, cost 1/2 u^2."""
    return QP.checked(np.eye(1), [0.0], np.array(a, float)[:, None], c, [lower], [upper])


def test_least_violation_splits_two_contradicting_rows_evenly():
    # u >= 2 and u <= 1: max(2 - u, u - 1) is least at u = 1.5, s* = 0.5.
    u, s_star = least_violation(_one_d([1.0, -1.0], [2.0, -1.0], -10.0, 10.0))
    np.testing.assert_allclose(u, [1.5], atol=1e-9)
    assert s_star == pytest.approx(0.5, abs=1e-9)


def test_least_violation_measures_rows_scaled():
    # 4u >= 8 is u >= 2 once scaled by 4, so the answer is again u = 1.5, s* = 0.5
    # (unscaled, max(8 - 4u, u - 1) would be least at u = 1.8).
    u, s_star = least_violation(_one_d([4.0, -1.0], [8.0, -1.0], -10.0, 10.0))
    np.testing.assert_allclose(u, [1.5], atol=1e-9)
    assert s_star == pytest.approx(0.5, abs=1e-9)


def test_least_violation_stays_in_the_box():
    # u >= 2 and u <= 1 with u <= 1.2: the box stops u at 1.2, s* = max(0.8, 0.2) = 0.8.
    u, s_star = least_violation(_one_d([1.0, -1.0], [2.0, -1.0], -1.0, 1.2))
    np.testing.assert_allclose(u, [1.2], atol=1e-9)
    assert s_star == pytest.approx(0.8, abs=1e-9)


def test_least_violation_without_rows_is_the_box_point_nearest_zero():
    qp = QP.checked(np.eye(2), np.zeros(2), lower=[1.0, -2.0], upper=[3.0, 2.0])
    u, s_star = least_violation(qp)
    np.testing.assert_array_equal(u, [1.0, 0.0])
    assert s_star == 0.0


def test_closest_least_violation_picks_the_qp_optimum_among_least_violators():
    # u1 >= 2 with u1 <= 1: s* = 1 at u1 = 1, any u2 in [-1, 1] is least-violating;
    # the cost 1/2 |u - (0, 0.3)|^2 picks u2 = 0.3.
    qp = QP.checked(np.eye(2), [0.0, -0.3], [[1.0, 0.0]], [2.0], [-1, -1], [1, 1])
    u, s_star = closest_least_violation(qp)
    np.testing.assert_allclose(u, [1.0, 0.3], atol=1e-8)
    assert s_star == pytest.approx(1.0, abs=PRIMAL_TOL)


def test_closest_least_violation_of_a_feasible_qp_is_its_optimum():
    qp = QP.checked(np.eye(2), [-1.0, 0.0], [[1.0, 1.0]], [1.0], [-1, -1], [0.5, 2])
    u, s_star = closest_least_violation(qp)
    np.testing.assert_allclose(u, [0.5, 0.5], atol=1e-8)
    assert s_star <= PRIMAL_TOL


@st.composite
def random_qps(draw):
    n, k = draw(st.integers(1, 3)), draw(st.integers(1, 4))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    H = M @ M.T + 0.1 * np.eye(n)
    A, c = rng.normal(size=(k, n)), 2 * rng.normal(size=k)
    return QP.checked(H, rng.normal(size=n), A, c, -rng.uniform(0.1, 1, n), rng.uniform(0.1, 1, n))


@settings(max_examples=100, deadline=None)
@given(random_qps())
def test_closest_least_violation_is_inside_the_box_exactly(qp):
    u, _ = closest_least_violation(qp)
    assert np.all(qp.lower <= u)
    assert np.all(u <= qp.upper)


@settings(max_examples=100, deadline=None)
@given(random_qps())
def test_closest_least_violation_violates_no_more_than_the_lp_optimum(qp):
    _, s_lp = least_violation(qp)
    _, s_star = closest_least_violation(qp)
    assert s_star <= s_lp + PRIMAL_TOL


# --- the certified least violation, reused by the fallback --------------------------------


@pytest.mark.parametrize("k", [1, 2, 3])  # closed forms (1, 2 rows) and the LP (3 rows)
def test_certified_infeasible_solution_carries_the_least_violation(k):
    rng = np.random.default_rng(k)
    A = rng.normal(size=(k, 3))
    c = np.abs(A).sum(axis=1) + 1.0 + rng.uniform(size=k)  # out of reach of |u| <= 1
    qp = QP(np.eye(3), rng.normal(size=3), A, c, -np.ones(3), np.ones(3))
    sol = solve_qp(qp, "daqp")
    assert sol.status is QPStatus.INFEASIBLE
    _, s_lp = least_violation(qp)
    assert sol.least_violation == pytest.approx(s_lp, rel=1e-9, abs=1e-12)
    given_u, given_s = closest_least_violation(qp, sol.least_violation)
    fresh_u, fresh_s = closest_least_violation(qp)
    np.testing.assert_array_equal(given_u, fresh_u)
    assert given_s == fresh_s


def test_an_optimal_solution_has_no_least_violation():
    qp = QP(
        np.eye(2), np.zeros(2), np.array([[1.0, 0.0]]), np.array([0.5]), -np.ones(2), np.ones(2)
    )
    sol = solve_qp(qp, "daqp")
    assert sol.status is QPStatus.OPTIMAL and math.isnan(sol.least_violation)
