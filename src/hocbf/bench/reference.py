"""Plain reference implementations of the same filter QPs, as one would write them by hand.

Each builds the QP rows from the state with NumPy (closed forms on the double integrator;
the CasADi Functions called the ordinary way on the arm), then solves
``min ||u - u_nom||^2  s.t.  A u >= c,  lower <= u <= upper`` with cvxpy (a parametrised
problem built once, default solver) or quadprog. They return u, or None where their
solver reports the QP infeasible; the benchmark checks them against hocbf's answers.
Optional: cvxpy (``pip install 'hocbf[bench]'``) and quadprog (the ``quadprog`` extra).
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable

import numpy as np

from hocbf.bench.problems import DI_DISCS, DI_GAINS, Problem
from hocbf.filters.feasibility_filter import FeasibilityGuaranteedFilter

Rows = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
Solver = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray | None]


def missing(module: str) -> bool:
    return importlib.util.find_spec(module) is None


# --- rows -------------------------------------------------------------------------------


def di_plain_rows(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """QP (13) rows of the first disc on the double integrator, by hand."""
    (center, radius), (k1, k2) = DI_DISCS[0], DI_GAINS
    d, v = x[:2] - np.asarray(center), x[2:]
    b = d @ d - radius**2
    psi1 = 2 * d @ v + k1 * b
    c = -(2 * v @ v + k1 * 2 * d @ v + k2 * psi1)
    return (2 * d)[None, :], np.array([c])


def casadi_plain_rows(problem: Problem) -> Rows:
    """Rows of every barrier from ``HOCBF.constraint`` (CasADi called with NumPy)."""

    def rows(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pairs = [bar.constraint(x) for bar in problem.barriers]
        return np.array([a for a, _ in pairs]), np.array([c for _, c in pairs])

    return rows


def casadi_fg_rows(flt: FeasibilityGuaranteedFilter) -> Rows:
    """QP (20) rows from the filter's step Function called the ordinary CasADi way
    (NumPy arguments, a QP copy per call): the general path the prepared buffers avoid."""

    def rows(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        qp = flt.build_qp(0.0, x, np.zeros(flt.system.n_controls))
        return qp.A, qp.c

    return rows


# --- solvers ----------------------------------------------------------------------------


def quadprog_solver(lower: np.ndarray, upper: np.ndarray) -> Solver:
    import quadprog

    n = lower.size
    G, eye = np.eye(n), np.eye(n)

    def solve(A: np.ndarray, c: np.ndarray, u_nom: np.ndarray) -> np.ndarray | None:
        C = np.vstack([A, eye, -eye]).T
        b = np.concatenate([c, lower, -upper])
        try:
            return quadprog.solve_qp(G, u_nom, C, b, 0)[0]
        except ValueError:  # "constraints are inconsistent"
            return None

    return solve


def cvxpy_solver(lower: np.ndarray, upper: np.ndarray, k: int) -> Solver:
    import cvxpy as cp

    n = lower.size
    u = cp.Variable(n)
    A, c, u_nom = cp.Parameter((k, n)), cp.Parameter(k), cp.Parameter(n)
    problem = cp.Problem(
        cp.Minimize(cp.sum_squares(u - u_nom)), [A @ u >= c, u >= lower, u <= upper]
    )

    def solve(A_: np.ndarray, c_: np.ndarray, u_nom_: np.ndarray) -> np.ndarray | None:
        A.value, c.value, u_nom.value = A_, c_, u_nom_
        problem.solve()
        if problem.status not in ("optimal", "optimal_inaccurate"):
            return None
        return np.asarray(u.value, dtype=float)

    return solve


def step(rows: Rows, solver: Solver) -> Callable[[float, np.ndarray, np.ndarray], object]:
    """A filter step ``(t, x, u_nom) -> u | None`` from a row builder and a QP solver."""

    def run(t: float, x: np.ndarray, u_nom: np.ndarray):
        A, c = rows(x)
        return solver(A, c, u_nom)

    return run
