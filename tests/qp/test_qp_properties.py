"""Property tests of the QP layer on hard QPs, judged by an independent LP and solver.

Cases (tests/qp/qp_cases.py): NaN/inf entries, widely scaled, tiny, duplicate, nearly
parallel and zero rows, equal bounds, half-infinite boxes, ill-conditioned H. For every
path (solve_qp with DAQP and quadprog, PreparedQP): no OPTIMAL with non-finite data or
with a violation above PRIMAL_TOL (recomputed independently), no INFEASIBLE the judge's
LP disagrees with, no OPTIMAL point outside the box, and an OPTIMAL objective no worse
than clarabel's (an interior-point method sharing no code with DAQP).
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from qp_cases import KINDS, finite, judge, make_case, violation

from hocbf.errors import ArgumentTypeError, DimensionError
from hocbf.qp import PRIMAL_TOL, QP, QPStatus, available_solvers, solve_qp
from hocbf.qp.backends import RawFlag, solve_clarabel
from hocbf.qp.fast import PreparedQP

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
cases = st.builds(
    lambda kind, seed: (kind, make_case(np.random.default_rng(seed), kind)),
    st.sampled_from(KINDS),
    st.integers(0, 2**32 - 1),
)
_PREPARED: dict[tuple[int, int], PreparedQP] = {}


def _unit_rows(qp: QP) -> QP:
    """The same QP with each row and its bound divided by the row's inf-norm (zero rows kept)."""
    norms = np.abs(qp.A).max(axis=1, initial=0.0)
    s = np.where(norms > 0, norms, 1.0)
    return QP(qp.H, qp.q, qp.A / s[:, None], qp.c / s, qp.lower, qp.upper, qp.row_names)


def prepared_solve(qp: QP):
    prepared = _PREPARED.get((qp.n, qp.k))
    if prepared is None:
        prepared = _PREPARED[(qp.n, qp.k)] = PreparedQP(qp.n, qp.k)
    prepared.H[:], prepared.f[:], prepared.A[:] = qp.H, qp.q, qp.A
    prepared.blower[: qp.n], prepared.blower[qp.n :] = qp.lower, qp.c
    prepared.bupper[: qp.n] = qp.upper
    return prepared.solve()


PATHS = {"daqp": lambda qp: solve_qp(qp, "daqp"), "prepared": prepared_solve}
if "quadprog" in available_solvers():
    PATHS["quadprog"] = lambda qp: solve_qp(qp, "quadprog")


def objective(qp: QP, u: np.ndarray) -> float:
    return float(0.5 * u @ qp.H @ u + qp.q @ u)


@pytest.mark.parametrize("path", sorted(PATHS))
@SETTINGS
@given(case=cases)
def test_no_wrong_optimal_or_infeasible_answer(path, case):
    kind, qp = case
    sol = PATHS[path](qp)
    verdict = judge(qp, sol)
    assert not verdict.optimal_nonfinite, sol
    assert not verdict.optimal_violating, (violation(qp, sol.u), sol)
    assert not verdict.out_of_bounds, sol
    assert not verdict.uncertified_infeasible, sol
    if not finite(qp):
        assert sol.status is QPStatus.FAILED and "not finite" in sol.reason


@SETTINGS
@given(case=cases)
@example(case=("tiny", make_case(np.random.default_rng(61443), "tiny")))
def test_optimal_objective_is_no_worse_than_an_independent_solver(case):
    kind, qp = case
    sol = solve_qp(qp, "daqp")
    if sol.status is not QPStatus.OPTIMAL or kind == "ill_conditioned":
        return
    # Clarabel's tolerances are absolute: on rows of norm 1e-9 a point it calls feasible
    # may violate them by 1e-6 in the scaled measure, which buys it a lower objective than
    # any feasible point (seed 61443, kind "tiny": 2.4e-6). The same QP with every row
    # divided by its inf-norm has the same optimum and meets its tolerances in that measure.
    ref = solve_clarabel(_unit_rows(qp))
    if ref.flag is not RawFlag.OPTIMAL or violation(qp, ref.u) > PRIMAL_TOL:
        return  # the reference could not give a feasible point to compare with
    ours, theirs = objective(qp, sol.u), objective(qp, ref.u)
    assert ours <= theirs + 1e-6 * (1.0 + abs(theirs)), (ours, theirs)


@SETTINGS
@given(
    seed=st.integers(0, 2**32 - 1),
    exponents=st.lists(st.floats(-8.0, 8.0), min_size=5, max_size=5),
)
def test_row_scaling_changes_neither_status_nor_point(seed, exponents):
    # The measure and DAQP's input are row-scale invariant: scaling a_i, c_i by s_i > 0
    # describes the same half-space, so the answer must not change.
    qp = make_case(np.random.default_rng(seed), "plain")
    s = 10.0 ** np.array(exponents[: qp.k])
    scaled = QP(qp.H, qp.q, qp.A * s[:, None], qp.c * s, qp.lower, qp.upper)
    a, b = solve_qp(qp, "daqp"), solve_qp(scaled, "daqp")
    assert a.status is b.status
    if a.status is QPStatus.OPTIMAL:
        np.testing.assert_allclose(a.u, b.u, atol=1e-6 * (1 + np.abs(a.u).max()))


@pytest.mark.parametrize("where", ["H", "q", "A", "c", "lower", "upper"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_entry_is_failed_with_the_entry_named(where, bad):
    data = {
        "H": np.eye(2),
        "q": np.zeros(2),
        "A": np.array([[1.0, 0.0]]),
        "c": np.array([-1.0]),
        "lower": -np.ones(2),
        "upper": np.ones(2),
    }
    if where in ("lower", "upper") and bad == np.inf:
        bad = np.inf if where == "lower" else -np.inf  # the only invalid infinite sides
    data[where][-1 if where != "A" else 0] = bad
    qp = QP(*data.values())
    for path, solve in PATHS.items():
        sol = solve(qp)
        assert sol.status is QPStatus.FAILED, (path, sol)
        name = where if where not in ("lower", "upper") else "box of u"
        assert name in sol.reason and "not finite" in sol.reason, (path, sol.reason)


def test_solve_qp_of_something_else_is_a_named_type_error():
    with pytest.raises(ArgumentTypeError, match="qp must be a hocbf.qp.QP"):
        solve_qp(None)


@pytest.mark.parametrize("n, k", [(0, 1), (2, -1), (True, 1), (2.0, 1)])
def test_prepared_qp_sizes_are_checked(n, k):
    with pytest.raises(DimensionError, match="must be an integer"):
        PreparedQP(n, k)
