"""The quadprog adapter always returns: data it could loop forever on are not passed."""

import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from hocbf.qp import QP, QPStatus, available_solvers, solve_qp
from hocbf.qp.backends import RawFlag, quadprog_precondition, solve_quadprog

pytestmark = pytest.mark.skipif("quadprog" not in available_solvers(), reason="needs quadprog")

# Found by the fuzz hunt: quadprog 0.1.14 never returns on this QP (H = 1e-300 makes its
# step lengths overflow); Ctrl-C cannot stop it. DAQP certifies it infeasible at once.
HANG = textwrap.dedent(
    """
    import numpy as np
    from hocbf.qp import QP
    A = np.array([[1.0573182492959047e+07], [3.7065874380489811e+06],
                  [-1.8295063473358906e+06], [5.5438675181111252e-01],
                  [-2.2873186943456349e-12], [-2.7178234857222574e-09]])
    c = np.array([1.3269730817805856e+07, -6.4409361950711650e+05, 1.5233640716439032e+05,
                  8.2791862491948920e-01, -2.3165435605954596e-12, 1.1817308277773928e-09])
    qp = QP(np.array([[1e-300]]), np.array([0.1908073392222627]), A, c,
            np.array([-1.2135197776943837e+29]), np.array([216.24805459148345]))
    """
)


def run_with_time_limit(body: str, seconds: float = 60.0) -> str:
    """Run ``HANG + body`` in a fresh interpreter; a hang fails the test, not CI."""
    code = HANG + textwrap.dedent(body)
    try:
        done = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=seconds
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"the quadprog call did not return within {seconds} s")
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_quadprog_returns_on_the_qp_it_loops_forever_on():
    # one interpreter for both calls: importing hocbf costs seconds
    out = run_with_time_limit(
        """
        from hocbf.qp import solve_qp
        from hocbf.qp.backends import solve_quadprog
        raw = solve_quadprog(qp)
        print(raw.flag.name, raw.message)
        print(solve_qp(qp, "quadprog").status.name, solve_qp(qp, "daqp").status.name)
        """
    )
    first, second = out.splitlines()
    assert first.startswith("ERROR quadprog not called: |q| = 1.908e+299 > 1e+100")
    assert second == "FAILED INFEASIBLE"


@pytest.mark.parametrize(
    "H, q, message",
    [
        (np.diag([1.0, 1e-16]), np.zeros(2), r"cond\(H\) = 1.000e\+16"),
        (np.diag([1.0, -1.0]), np.zeros(2), r"not positive definite"),
        (np.eye(2) * 1e-200, np.ones(2), r"\|q\| = 1.000e\+200"),
        (np.eye(2), np.array([np.nan, 0.0]), r"data not finite"),
    ],
)
def test_precondition_names_what_quadprog_cannot_take(H, q, message):
    qp = QP(H, q, np.zeros((0, 2)), np.zeros(0), -np.ones(2), np.ones(2))
    assert quadprog_precondition(qp) is not None
    raw = solve_quadprog(qp)
    assert raw.flag is RawFlag.ERROR
    assert re.search(message, raw.message), raw.message


def test_scaled_rows_and_zero_rows_still_give_the_optimum():
    # rows 1e-9 (u0 + u1) >= 1e-9 and 0 u >= -1 (a zero row, satisfied): u = (0.5, 0.5)
    qp = QP.checked(np.eye(2), np.zeros(2), [[1e-9, 1e-9], [0.0, 0.0]], [1e-9, -1.0])
    sol = solve_qp(qp, "quadprog")
    assert sol.status is QPStatus.OPTIMAL
    np.testing.assert_allclose(sol.u, [0.5, 0.5], atol=1e-9)


def test_zero_row_that_cannot_hold_is_certified_infeasible():
    qp = QP.checked(np.eye(1), np.zeros(1), [[0.0]], [1.0], [-1.0], [1.0])
    assert solve_qp(qp, "quadprog").status is QPStatus.INFEASIBLE


def test_equal_bounds_are_equalities_not_an_inconsistency():
    # u0 fixed at 0.5 by its bounds, u0 + u1 >= 1: u = (0.5, 0.5). As two opposite
    # inequalities quadprog called such QPs "inconsistent".
    qp = QP.checked(np.eye(2), np.zeros(2), [[1.0, 1.0]], [1.0], [0.5, -2.0], [0.5, 2.0])
    sol = solve_qp(qp, "quadprog")
    assert sol.status is QPStatus.OPTIMAL
    np.testing.assert_allclose(sol.u, [0.5, 0.5], atol=1e-9)
