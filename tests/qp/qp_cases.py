"""Random QPs of the hard kinds, and an independent judge of a solver's answer.

Shared by the property tests (tests/qp/test_qp_properties.py, driven by hypothesis) and
the fuzz benchmark (`tests/qp/fuzz_qp.py`, driven by a seeded NumPy generator). Every case
is a plain :class:`hocbf.qp.QP` (not ``QP.checked``), so non-finite data reach the solver.

The judge never calls hocbf's verification code: it recomputes the documented violation
measure itself and decides feasibility with its own HiGHS LP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from hocbf.qp import PRIMAL_TOL, QP, QPSolution, QPStatus

KINDS = (
    "plain",
    "scaled",
    "tiny",
    "duplicate",
    "parallel",
    "zero",
    "equal_bounds",
    "half_infinite",
    "ill_conditioned",
    "nonfinite",
)
"""Case kinds; every kind but "nonfinite" has finite data."""

# Rows with an inf-norm below this are the constant constraint 0 >= c in their own units
# (scale 1), as qp.verify documents.
_FLOOR = 1e-12


def _scale(norm):
    return np.where(norm >= _FLOOR, norm, 1.0)


# "Clearly feasible": some input in the box satisfies every row with this much margin
# (geometric distance), so a FAILED answer there is the solver's fault, not round-off.
CLEAR_MARGIN = 1e-3


def make_case(rng: np.random.Generator, kind: str) -> QP:
    """One random QP of ``kind`` (see :data:`KINDS`): n in 1..4 inputs, k in 0..5 rows."""
    n = int(rng.integers(1, 5))
    k = int(rng.integers(1 if kind != "plain" else 0, 6))
    M = rng.standard_normal((n, n))
    H = M @ M.T + 0.1 * np.eye(n)
    if kind == "ill_conditioned":
        Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
        H = Q @ np.diag(10.0 ** rng.uniform(-6, 6, n)) @ Q.T
        H = 0.5 * (H + H.T)
    q = rng.standard_normal(n) * 10.0 ** rng.uniform(-1, 2)
    A = rng.standard_normal((k, n))
    c = rng.standard_normal(k) * rng.uniform(0, 3)
    width = 10.0 ** rng.uniform(-1, 2, n)
    lower, upper = -width * rng.uniform(0.1, 1, n), width * rng.uniform(0.1, 1, n)
    if kind == "scaled":
        s = 10.0 ** rng.uniform(-8, 8, k)
        A, c = A * s[:, None], c * s
    elif kind == "tiny":
        s = 10.0 ** rng.uniform(-11, -3, k)
        A, c = A * s[:, None], c * s
    elif kind == "duplicate":
        i = int(rng.integers(k))
        factor = 10.0 ** rng.uniform(-4, 4)
        A = np.vstack((A, factor * A[i]))
        c = np.append(c, factor * c[i] + rng.choice([0.0, 1e-9, -1e-9]) * factor)
    elif kind == "parallel":
        i = int(rng.integers(k))
        A = np.vstack((A, A[i] + 10.0 ** rng.uniform(-12, -6) * rng.standard_normal(n)))
        c = np.append(c, c[i] + 10.0 ** rng.uniform(-12, -3) * rng.standard_normal())
    elif kind == "zero":
        i = int(rng.integers(k))
        A[i] = 0.0
        c[i] = rng.choice([0.0, -1.0, 1.0, 1e-15, -1e-15])
    elif kind == "equal_bounds":
        j = rng.random(n) < 0.6
        lower[j] = upper[j] = rng.uniform(-1, 1, int(j.sum()))
    elif kind == "half_infinite":
        lower[rng.random(n) < 0.5] = -np.inf
        upper[rng.random(n) < 0.5] = np.inf
    elif kind == "nonfinite":
        H, q, A, c, lower, upper = _poison(rng, H, q, A, c, lower, upper)
    return QP(*(np.ascontiguousarray(a, dtype=float) for a in (H, q, A, c, lower, upper)))


def _poison(rng, H, q, A, c, lower, upper):
    """Put one NaN or inf into H, q, A or c, or a NaN into a bound."""
    bad = rng.choice([np.nan, np.inf, -np.inf])
    where = rng.choice(["H", "q", "A", "c", "lower", "upper"])
    arrays = {"H": H, "q": q, "A": A, "c": c, "lower": lower, "upper": upper}
    arr = arrays[where]
    if where in ("lower", "upper"):
        bad = np.nan
    arr.flat[int(rng.integers(arr.size))] = bad
    return H, q, A, c, lower, upper


def finite(qp: QP) -> bool:
    """True when H, q, A, c are finite and no bound is NaN (the data a QP may carry)."""
    data = (qp.H, qp.q, qp.A, qp.c)
    return all(np.isfinite(a).all() for a in data) and not (
        np.isnan(qp.lower).any() or np.isnan(qp.upper).any()
    )


def violation(qp: QP, u: np.ndarray) -> float:
    """Documented measure, recomputed here: worst of the box violations and of
    ``(c_i - a_i u) / max(||a_i||_inf, 1e-12)`` over the rows; inf for a non-finite u."""
    if not np.isfinite(u).all():
        return math.inf
    worst = max(0.0, float((qp.lower - u).max()), float((u - qp.upper).max()))
    for a, ci in zip(qp.A, qp.c, strict=True):
        worst = max(worst, (ci - float(a @ u)) / float(_scale(np.abs(a).max())))
    return worst


def geometric_violation(qp: QP, u: np.ndarray) -> float:
    """Worst Euclidean distance of ``u`` to a violated row's half-space (rows with
    ``||a||_2 > 0``), and to the box."""
    worst = max(0.0, float((qp.lower - u).max()), float((u - qp.upper).max()))
    for a, ci in zip(qp.A, qp.c, strict=True):
        norm = float(np.linalg.norm(a))
        if norm > 0:
            worst = max(worst, (ci - float(a @ u)) / norm)
    return worst


def best_margin(qp: QP) -> float:
    """Largest s such that some u in the box has every row's measure <= -s (HiGHS LP).

    Positive: strictly feasible by s; the QP is feasible within tolerance iff the result
    is >= -PRIMAL_TOL. Non-finite data are not judged (returns nan).
    """
    if not finite(qp):
        return math.nan
    if np.any(qp.lower > qp.upper):
        return -math.inf
    n, k = qp.n, qp.k
    if k == 0:
        return math.inf
    norms = _scale(np.abs(qp.A).max(axis=1))
    # max s  s.t.  (a_i u - c_i) / norm_i >= s, box; s capped so the LP stays bounded.
    A_ub = np.hstack((-qp.A / norms[:, None], np.ones((k, 1))))
    b_ub = -qp.c / norms
    bounds = [*zip(qp.lower, qp.upper, strict=True), (None, 1.0)]
    cost = np.zeros(n + 1)
    cost[n] = -1.0
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
    if res.status != 0:
        return math.nan
    return float(res.x[n])


@dataclass
class Verdict:
    """What is wrong with one answer (all False: nothing)."""

    optimal_nonfinite: bool = False  # OPTIMAL although the data are not finite
    optimal_violating: bool = False  # OPTIMAL with measure > PRIMAL_TOL
    out_of_bounds: bool = False  # OPTIMAL u outside the box by more than PRIMAL_TOL
    uncertified_infeasible: bool = False  # INFEASIBLE while the LP finds a feasible point
    failed_clearly_feasible: bool = False  # FAILED while the LP margin is >= CLEAR_MARGIN
    geometric_1e4: bool = False  # OPTIMAL with a row violated by > 1e-4 geometrically


def judge(qp: QP, sol: QPSolution, margin: float | None = None) -> Verdict:
    """Compare ``sol`` with the independent measure and LP (see :class:`Verdict`);
    ``margin`` is :func:`best_margin` of ``qp`` if already known."""
    v = Verdict()
    ok_data = finite(qp)
    if sol.status is QPStatus.OPTIMAL:
        if not ok_data:
            v.optimal_nonfinite = True
            return v
        measure = violation(qp, sol.u)
        v.optimal_violating = measure > PRIMAL_TOL
        v.geometric_1e4 = geometric_violation(qp, sol.u) > 1e-4
        box = max(0.0, float((qp.lower - sol.u).max()), float((sol.u - qp.upper).max()))
        v.out_of_bounds = box > PRIMAL_TOL
        return v
    if not ok_data:
        return v
    if margin is None:
        margin = best_margin(qp)
    if sol.status is QPStatus.INFEASIBLE:
        v.uncertified_infeasible = margin >= -PRIMAL_TOL
    elif sol.status is QPStatus.FAILED:
        v.failed_clearly_feasible = margin >= CLEAR_MARGIN
    return v
