"""Certificates of the least violation that an LP solver's tolerances cannot fool.

A QP's least worst scaled violation (the measure of :mod:`hocbf.qp.verify`) is bracketed
from both sides, each side checked in the QP's own data and scale:

* **from above** by a point: the worst violation of a box point, computed by
  :func:`hocbf.qp.verify.residual`'s rule from the true rows. A QP with such a point at
  <= PRIMAL_TOL is feasible, whatever any solver said;
* **from below** by a Farkas-type bound: for weights ``y >= 0`` with ``sum y = 1`` on the
  unit rows ``(a_i / s_i, c_i / s_i)``, every u in the box has worst violation at least
  ``g(y) = y'c~ - max_{u in box} (y'A~) u``. The bound is evaluated from the true data
  (never from an LP solver's internal copy, which drops entries below its
  ``small_matrix_value``, 1e-9 for HiGHS) and a round-off margin is subtracted
  (:func:`farkas_bound`). A QP is *certified* infeasible only if that bound exceeds
  PRIMAL_TOL.

The weights come from the dual of the least-violation LP, solved with HiGHS twice: with
the rows at unit inf-norm, and with the columns equilibrated as well (another scale, in
which an entry HiGHS dropped in the first is of order one). Rows that are exactly zero
are constants (violation ``c_i``: their scale is 1) and never reach HiGHS.

Round-off rule (the one promise that is not exact): a column's combined coefficient
``(y'A~)_j`` counts as zero when it is within ``GAMMA * sum_i y_i |A~_ij|`` of zero, the
error bound of evaluating it in float64; on a column with an infinite bound that is the
only way any certificate can exist.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from hocbf.qp.problem import QP, row_scales

EPS = float(np.finfo(float).eps)
# Tolerances handed to HiGHS, well below PRIMAL_TOL so the certificate decides it.
_HIGHS_OPTIONS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
# HiGHS reads |value| >= 1e20 as infinite: finite LP data beyond this are not handed to it.
_HIGHS_FINITE = 1e19


def gamma(terms: int) -> float:
    """Relative error bound of a float64 sum of ``terms`` products (Higham's gamma_n,
    doubled for the products and the final subtraction)."""
    return 2.0 * (terms + 2) * EPS


@dataclass(frozen=True, slots=True)
class Bracket:
    """The least worst scaled violation v* of a QP, bracketed.

    lower: proved ``v* >= lower`` (after the round-off margin; -inf: nothing proved).
    upper: worst violation of ``point`` (inf when there is none), so ``v* <= upper``.
    point: (n,) a box point, or None.
    value: the best estimate of v* (the closed form, or ``upper``), for messages and the
        fallback's relaxation.
    """

    lower: float
    upper: float
    point: np.ndarray | None
    value: float


def reach(r: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """(n,) ``max_{l_j <= u_j <= h_j} r_j u_j`` per coordinate; 0 where r_j == 0 (never
    0 * inf), +inf where r_j points to an infinite bound."""
    with np.errstate(invalid="ignore"):
        out = np.where(r > 0, r * upper, np.where(r < 0, r * lower, 0.0))
    return out


def farkas_bound(qp_A: np.ndarray, qp_c: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 y: np.ndarray) -> float:  # fmt: skip
    """Proved lower bound on the least worst violation of the rows ``A u >= c`` (k, n),
    each divided by qp.verify's scale, over the box, from weights ``y`` (k,); -inf when
    they prove nothing.

    ``g(y) = (y'c~ - sum_j reach_j(y'A~)) / sum y`` (y clipped at 0), evaluated exactly
    in rational arithmetic from the float data (the unit rows ``a_i / s_i``, ``c_i / s_i``
    exactly, not their float roundings), then rounded down. The one inexact rule: a
    combined coefficient that points to an infinite bound and is within
    ``gamma(k) (y'|A~|)_j`` of zero counts as zero (module docstring).
    """
    y = np.maximum(np.nan_to_num(y, nan=0.0, posinf=0.0), 0.0)
    support = np.flatnonzero(y > 0)
    if support.size == 0:
        return -math.inf
    k, n = qp_A.shape
    scale = row_scales(qp_A)
    ys = [Fraction(float(y[i])) / Fraction(float(scale[i])) for i in support]
    total = sum(Fraction(float(y[i])) for i in support)
    value = sum(w * Fraction(float(qp_c[i])) for w, i in zip(ys, support, strict=True))
    A_unit = np.abs(qp_A[support] / scale[support, None])
    mag = y[support] @ A_unit
    for j in range(n):
        r = sum(w * Fraction(float(qp_A[i, j])) for w, i in zip(ys, support, strict=True))
        if r == 0:
            continue
        bound = upper[j] if r > 0 else lower[j]
        if math.isinf(bound):
            if abs(float(r)) <= gamma(k) * float(mag[j]):
                continue  # round-off of HiGHS's dual (the one inexact rule)
            return -math.inf
        value -= r * Fraction(float(bound))
    out = value / total
    # rounded down: float() rounds to nearest, so step one ulp towards -inf if needed
    f = float(out)
    return f if Fraction(f) <= out else math.nextafter(f, -math.inf)


def unit_rows(qp: QP) -> tuple[np.ndarray, np.ndarray]:
    """The rows divided by qp.verify's scale (k, n) and (k,)."""
    scale = row_scales(qp.A)
    return qp.A / scale[:, None], qp.c / scale


def _lp(A: np.ndarray, c: np.ndarray, lower: np.ndarray, upper: np.ndarray,
        col: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:  # fmt: skip
    """HiGHS on ``min s  s.t.  A D v + s >= c,  lower/D <= v <= upper/D,  s >= 0`` with
    D = diag(col) > 0; returns (u = D v, row weights y >= 0), None where it failed."""
    from scipy.optimize import linprog  # on demand: scipy.optimize is 0.3 s of import hocbf

    k, n = A.shape
    AD = A * col[None, :]
    # a bound HiGHS would read as infinite is dropped (a relaxation: the point is clipped
    # and measured, the Farkas bound uses the true box); rows that large are refused
    lo = np.where(lower / col <= -_HIGHS_FINITE, -np.inf, lower / col)
    hi = np.where(upper / col >= _HIGHS_FINITE, np.inf, upper / col)
    data = np.concatenate((AD.ravel(), c))
    if data.size and float(np.abs(data).max()) >= _HIGHS_FINITE:
        return None, None
    cost = np.zeros(n + 1)
    cost[n] = 1.0
    A_ub = np.hstack((-AD, -np.ones((k, 1))))
    bounds = np.vstack((np.column_stack((lo, hi)), [[0.0, np.inf]]))
    try:
        res = linprog(cost, A_ub=A_ub, b_ub=-c, bounds=bounds, method="highs",
                      options=_HIGHS_OPTIONS)  # fmt: skip
    except ValueError:  # HiGHS refused the model: no point, no certificate
        return None, None
    if res.status != 0 or res.x is None:
        return None, None
    u = res.x[:n] * col
    marginals = getattr(getattr(res, "ineqlin", None), "marginals", None)
    y = None if marginals is None else -np.asarray(marginals, dtype=float)
    return u, y


def polish(A: np.ndarray, lower: np.ndarray, upper: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Weights y moved (least squares on their support) so that the combined coefficient
    of every column whose needed bound is infinite vanishes; HiGHS meets dual
    feasibility only to its tolerance (1e-10), which an infinite bound turns into -inf."""
    y = np.maximum(np.nan_to_num(y, nan=0.0), 0.0)
    for _ in range(3):
        r = y @ A
        mag = y @ np.abs(A)
        r = np.where(np.abs(r) <= gamma(A.shape[0]) * mag, 0.0, r)
        bad = ((r > 0) & ~np.isfinite(upper)) | ((r < 0) & ~np.isfinite(lower))
        support = y > 0
        if not bad.any() or not support.any():
            break
        B = A[np.ix_(support, bad)]  # (|S|, |J|): want (y_S + d)' B = 0
        d, *_ = np.linalg.lstsq(B.T, -(y[support] @ B), rcond=None)
        y = y.copy()
        y[support] = np.maximum(y[support] + d, 0.0)
    return y


def column_scales(A: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """(n,) column scales D for unit rows A: each column's largest entry becomes 1 (1 for
    an empty column), rounded to powers of two so that scaling is exact."""
    big = np.abs(A).max(axis=0) if A.shape[0] else np.ones(A.shape[1])
    col = np.where(big > 0, 1.0 / np.where(big > 0, big, 1.0), 1.0)
    return np.exp2(np.round(np.log2(col)))


def bracket_lp(qp: QP, violation) -> Bracket:
    """The least violation of ``qp`` (finite data, vacuous rows dropped) bracketed by two
    HiGHS LPs (unit rows; unit rows and unit columns). ``violation(u)`` is the worst
    scaled row violation of a box point (qp.verify's)."""
    A, c = unit_rows(qp)
    zero = ~(qp.A != 0).any(axis=1)
    const = float(c[zero].max()) if zero.any() else -math.inf  # a zero row: 0 >= c_i
    A, c = A[~zero], c[~zero]
    raw_A, raw_c = qp.A[~zero], qp.c[~zero]
    lower, upper = qp.lower, qp.upper
    best_u, best, proved = None, math.inf, max(const, 0.0) if zero.any() else -math.inf
    if A.shape[0] == 0:
        u = np.clip(np.zeros(qp.n), lower, upper)
        v = max(0.0, const)
        return Bracket(v, v, u, v)
    for col in (np.ones(qp.n), column_scales(A, lower, upper)):
        u, y = _lp(A, c, lower, upper, col)
        if u is not None:
            u = np.clip(u, lower, upper)
            v = violation(u)
            if v < best:
                best_u, best = u, v
        if y is not None:
            bound = farkas_bound(raw_A, raw_c, lower, upper, polish(A, lower, upper, y))
            proved = max(proved, const, bound) if zero.any() else max(proved, bound)
        if best <= max(proved, 0.0) * (1.0 + 1e-9) + 1e-12:
            break  # bracket closed: the second scale is not needed
    return Bracket(proved, best, best_u, best if best_u is not None else max(proved, 0.0))


def closed_form_margin(A: np.ndarray, c: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                       y: np.ndarray) -> float:  # fmt: skip
    """Round-off margin of a closed-form value computed with weights y (k,) on unit rows
    (the same margin :func:`farkas_bound` subtracts)."""
    k, n = A.shape
    spread = np.maximum(np.abs(np.where(np.isfinite(lower), lower, 0.0)),
                        np.abs(np.where(np.isfinite(upper), upper, 0.0)))  # fmt: skip
    return gamma(k + n) * (float(y @ np.abs(c)) + float((y @ np.abs(A)) @ spread))
