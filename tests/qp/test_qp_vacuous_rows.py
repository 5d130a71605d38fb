"""Switched-off rows ``0 u >= -inf`` (a Type-2 filter's inactive sub-filters) are left out
of every verification; a row with c = -inf and a non-zero a is non-finite data."""

import numpy as np

from hocbf.qp import QP, QPStatus, closest_least_violation, solve_qp
from hocbf.qp.problem import drop_vacuous_rows

H, q = np.eye(2), np.array([-1.0, -1.0])
LO, HI = -np.ones(2), np.ones(2)
ROWS = np.array([[1.0, 0.0], [0.0, 1.0]])


def test_vacuous_rows_change_neither_the_answer_nor_the_certificate():
    for c in (np.array([0.5, 0.2]), np.array([2.0, 0.0])):  # feasible, then infeasible
        plain = QP(H, q, ROWS, c, LO, HI)
        padded = QP(H, q, np.vstack([ROWS, np.zeros((2, 2))]),
                    np.concatenate([c, [-np.inf, -np.inf]]), LO, HI)  # fmt: skip
        want, got = solve_qp(plain), solve_qp(padded)
        assert got.status is want.status
        if want.u is not None:
            np.testing.assert_allclose(got.u, want.u, atol=1e-12)
        np.testing.assert_allclose(
            closest_least_violation(padded)[0], closest_least_violation(plain)[0], atol=1e-12
        )
    assert drop_vacuous_rows(padded).k == 2


def test_a_minus_inf_row_with_a_non_zero_normal_is_failed_data():
    qp = QP(H, q, ROWS, np.array([-np.inf, 0.2]), LO, HI)
    assert drop_vacuous_rows(qp).k == 2
    assert solve_qp(qp).status is QPStatus.FAILED
