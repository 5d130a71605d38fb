"""Independent checks of a backend's answer, and the least-violation fallback input.

THE violation measure of the library (every residual in hocbf.qp uses it; its symbolic
form, for the compiled step and the rollout, is :mod:`hocbf.qp.measure`, its C form
``hocbf_residual`` in :mod:`hocbf.runtime`):

* general row i, ``a_i u >= c_i``, is divided by its scale ``s_i``
  (:func:`hocbf.qp.problem.row_scales`): ``||a_i||_inf`` where that is at least
  ``ROW_NORM_FLOOR`` = 1e-12, and its violation is ``(c_i - a_i u) / s_i``. That is the
  distance to the row's half-space in units of the row's own size: it bounds the
  Euclidean distance from above (``||a||_inf <= ||a||_2``), so rows written in tiny units
  (``1e-11 * b``) are enforced as strictly as unit rows, and rows in large units
  (torque-level rows ~1e3) are not judged more harshly;
* a zero row (``||a_i||_inf < ROW_NORM_FLOOR``) has no direction to measure along: it is
  the constant constraint ``0 >= c_i`` in its own units (scale 1), like a box side, and
  passes iff ``c_i - a_i u <= PRIMAL_TOL``;
* box bounds are rows of the identity, so their scale is 1;
* NaN anywhere (a NaN point, NaN data) makes the measure ``inf``, never 0.

The scale is idempotent (a row divided by it has scale 1), so the rows a filter's step
writes divided by it read the same to every reader.

With that measure:

* :func:`residual` of a point u is its worst violation;
* :func:`least_violation` minimises that worst violation over the box (an LP);
* a QP is *feasible within tolerance* iff the minimum is <= :data:`PRIMAL_TOL`;
  :func:`certify_infeasible` is True only where a lower bound on the minimum, proved
  from the QP's own data (:mod:`hocbf.qp.certificate`), exceeds it;
* DAQP is handed rows divided by the same ``s_i`` (``backends.solve_daqp``,
  ``fast.PreparedQP`` and the filters' steps), so its own primal tolerance speaks the
  same measure.

Data that are not finite (NaN/inf in H, q, A, c; a NaN bound, lower = +inf, upper =
-inf, lower > upper) are caught by :func:`data_fault` before any backend runs.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from hocbf.errors import DimensionError, HocbfError
from hocbf.qp.backends import RawFlag, solve_daqp
from hocbf.qp.certificate import Bracket, bracket_lp, closed_form_margin, farkas_bound, unit_rows

# ROW_NORM_FLOOR and row_scales live in problem.py (backends need them).
from hocbf.qp.problem import QP, ROW_NORM_FLOOR, QPError, drop_vacuous_rows, row_scales  # noqa: F401
from hocbf.qp.working_set import polish_working_set

log = logging.getLogger(__name__)


PRIMAL_TOL = 1e-6
"""A solution is OPTIMAL only if its :func:`residual` is <= PRIMAL_TOL; a QP is
certified infeasible only if its least worst scaled violation exceeds PRIMAL_TOL.
Equal to DAQP's default primal tolerance, so DAQP's own accepted points pass."""


class VerificationError(HocbfError, RuntimeError):
    """A certificate computation itself failed (an LP solver failure or a bug)."""


def data_fault(qp: QP) -> str | None:
    """Why ``qp``'s data cannot be solved, naming the entry; None when they are fine.

    Checks what the plain ``QP`` constructor does not: finiteness of H, q, A, c and a
    well-formed box (no NaN, lower < +inf, upper > -inf, lower <= upper). One fused sum
    and one box reduction decide the common case (about 5 us); only a suspicious QP is
    scanned entry by entry (an overflowing but finite sum then passes).
    """
    with np.errstate(all="ignore"):
        total = float(qp.H.sum()) + float(qp.q.sum()) + float(qp.A.sum()) + float(qp.c.sum())
        # lower - upper is NaN for a NaN bound or an inf - inf pair, > 0 for an empty box
        gap = float((qp.lower - qp.upper).max())
    if math.isfinite(total) and gap <= 0.0:
        return None
    for name, arr in (("H", qp.H), ("q", qp.q), ("A", qp.A), ("c", qp.c)):
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            where = tuple(bad[0].tolist())
            what = qp.row_label(where[0]) if name in ("A", "c") else f"index {where}"
            return f"{name}{list(where)} = {arr[where]} is not finite ({what})"
    for j in range(qp.n):
        lo, hi = float(qp.lower[j]), float(qp.upper[j])
        if math.isnan(lo) or math.isnan(hi) or lo == math.inf or hi == -math.inf or lo > hi:
            return (
                f"box of u[{j}] is not an interval with lower < +inf, upper > -inf and "
                f"lower <= upper: lower = {lo}, upper = {hi}"
            )
    return None


def _require_finite(qp: QP) -> None:
    fault = data_fault(qp)
    if fault is not None:
        raise QPError(f"QP data cannot be verified: {fault}")


def residual(qp: QP, u: np.ndarray) -> float:
    """Worst violation of ``u`` (n,) over the scaled rows and the box; 0 if none.

    Returns ``inf`` for a non-finite u and whenever NaN data (a row, a bound) make any
    violation NaN, so NaN can never pass a ``<= tol`` test.
    Hot path (called after every solve): the row scales are computed only when a row
    is actually violated, since scaling cannot turn a satisfied row into a violated one.
    """
    if u.shape != qp.q.shape:
        raise DimensionError(f"u must have shape (n,) = {qp.q.shape}, got {u.shape}")
    if not np.isfinite(u).all():
        return math.inf
    # One fused box expression: each numpy call costs ~1 us on arrays this small.
    worst = float(np.maximum(qp.lower - u, u - qp.upper).max())
    if qp.A.shape[0]:
        gap = qp.c - qp.A @ u
        top = float(gap.max())
        if top > 0.0:
            # c/s - (A/s) u with the fast path's operations and order (no BLAS, whose
            # fused multiply-adds would round differently), so both agree to the bit
            scale = row_scales(qp.A)
            rows = ((qp.A / scale[:, None]) * u).sum(axis=1)
            worst = max(worst, float((qp.c / scale - rows).max()))
        elif top != top:  # NaN: a NaN row or right-hand side
            return math.inf
    # NaN fails every comparison: test "not <=" so a NaN bound gives inf, not 0.
    if not worst <= math.inf:
        return math.inf
    return max(0.0, worst)


def worst_row(qp: QP, u: np.ndarray) -> str:
    """Label of the constraint (row or box side) that ``u`` violates most, for messages."""
    below, above = qp.lower - u, u - qp.upper
    i, j = int(np.argmax(below)), int(np.argmax(above))
    candidates = [(float(below[i]), f"the lower bound of u[{i}]")]
    candidates.append((float(above[j]), f"the upper bound of u[{j}]"))
    if qp.k:
        scaled = (qp.c - qp.A @ u) / row_scales(qp.A)
        i = int(np.argmax(scaled))
        candidates.append((float(scaled[i]), qp.row_label(i)))
    return max(candidates, key=lambda item: item[0])[1]


def _one_row_least_violation(qp: QP) -> float:
    """Closed-form least worst scaled violation for exactly one row ``a u >= c``.

    The best a box can do is ``max_{lower<=u<=upper} a u``: each coordinate sits at the
    bound matching the sign of ``a_j``. Zero coefficients are masked out rather than
    multiplied, since 0 * inf is NaN where the contribution is 0.
    """
    a = qp.A[0]
    pos, neg = a > 0, a < 0
    best = float(a[pos] @ qp.upper[pos] + a[neg] @ qp.lower[neg])
    return max(0.0, float((qp.c[0] - best) / row_scales(qp.A)[0]))


def _two_row_candidates(qp: QP) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, g(t), A~, c~) of :func:`_two_row_least_violation`: the candidate weights, the
    bound at each and the unit rows."""
    scale = row_scales(qp.A)
    A, c = qp.A / scale[:, None], qp.c / scale
    slope = A[0] - A[1]  # w(t) = A_1 t + A_2 (1 - t) = A_2 + t * slope
    moving = slope != 0
    kinks = -A[1][moving] / slope[moving]
    t = np.concatenate(([0.0, 1.0], kinks[(kinks > 0) & (kinks < 1)]))
    w = A[1] + t[:, None] * slope
    reach = np.maximum(w * qp.lower, w * qp.upper).sum(axis=1)
    return t, c[1] + t * (c[0] - c[1]) - reach, A, c


def _two_row_least_violation(qp: QP) -> float:
    """Exact least worst scaled violation for two rows and a finite box, by LP duality.

    For weights (t, 1 - t) on the scaled rows, every u in the box has worst violation at
    least  g(t) = t c_1 + (1 - t) c_2 - max_{u in box} w(t) u,  w(t) = t A_1 + (1 - t) A_2
    (rows divided by their scales); the least violation is max(0, max_t g) (minimax over
    a compact box). g is concave and piecewise linear with kinks where some w_j(t) = 0,
    so its maximum sits at t = 0, t = 1 or one of those at most n kinks.
    """
    return max(0.0, float(_two_row_candidates(qp)[1].max()))


def _closed_form_bracket(qp: QP) -> Bracket | None:
    """The exact least violation where a closed form exists (no row; one row; two rows
    in a finite box) with its proved lower bound (the value less the round-off margin of
    :func:`hocbf.qp.certificate.closed_form_margin`), else None. No point is known."""
    if qp.k == 0:
        return Bracket(0.0, 0.0, None, 0.0)
    if qp.k == 1:
        value = _one_row_least_violation(qp)
        A, c = unit_rows(qp)
        y = np.ones(1)
        lower = value - closed_form_margin(A, c, qp.lower, qp.upper, y)
    elif qp.k == 2 and np.isfinite(qp.lower).all() and np.isfinite(qp.upper).all():
        t, g, A, c = _two_row_candidates(qp)
        margins = np.array([closed_form_margin(A, c, qp.lower, qp.upper, np.array([ti, 1.0 - ti]))
                            for ti in t])  # fmt: skip
        value = max(0.0, float(g.max()))
        best = int(np.argmax(g - margins))
        lower = float(g[best] - margins[best])
        y = np.array([t[best], 1.0 - t[best]])
    else:
        return None
    if lower <= PRIMAL_TOL < value:
        # the float margin is inconclusive (huge bounds): the same weights, exactly
        lower = max(lower, farkas_bound(qp.A, qp.c, qp.lower, qp.upper, y))
    return Bracket(lower, value, None, value)


def least_violation_bracket(qp: QP, checked: bool = False) -> Bracket:
    """The least worst scaled violation of ``qp`` bracketed (:mod:`hocbf.qp.certificate`):
    a closed form where one exists, else two HiGHS LPs whose dual is checked as a Farkas
    bound in the QP's own data and whose points are measured by the true rows.

    ``checked=True``: the caller has dropped the switched-off rows and :func:`data_fault`
    passed. An empty box gives ``lower = upper = inf``.

    Raises:
        QPError: NaN/inf in H, q, A or c, or a NaN bound (``checked=False`` only).
    """
    if np.any(qp.lower > qp.upper):
        return Bracket(math.inf, math.inf, None, math.inf)
    if not checked:
        qp = drop_vacuous_rows(qp)
        _require_finite(qp)
    closed = _closed_form_bracket(qp)
    if closed is not None:
        return closed
    scale = row_scales(qp.A)
    return bracket_lp(qp, lambda u: _row_violation(qp, u, scale))


def least_violation(qp: QP) -> tuple[np.ndarray, float]:
    """The bounded input minimising the worst scaled row violation.

    Solves with HiGHS the LP over ``(u, s)``::

        min s   s.t.   A_i u / s_i + s >= c_i / s_i  (each row),  lower <= u <= upper,  s >= 0

    in two scales (unit rows; unit rows and columns) and keeps the better point
    (:func:`hocbf.qp.certificate.bracket_lp`). Exactly zero rows are constants.

    Returns:
        u: (n,) a minimiser, inside the box exactly (clipped, then measured).
        s_star: worst scaled violation of that u (recomputed from u, not taken from the
            LP, so that ``u`` and ``s_star`` agree to the last bit).

    Raises:
        VerificationError: the box is empty, or HiGHS gave no point in either scale.
        QPError: the data are not finite.
    """
    if np.any(qp.lower > qp.upper):
        raise VerificationError("the box is empty (lower > upper); nothing can be bounded")
    _require_finite(qp)
    if qp.k == 0:
        # Any point in the box violates nothing; take the one closest to 0.
        return np.clip(np.zeros(qp.n), qp.lower, qp.upper), 0.0
    scale = row_scales(qp.A)
    found = bracket_lp(qp, lambda u: _row_violation(qp, u, scale))
    if found.point is None:
        raise VerificationError(
            "least-violation LP gave no point in either scale (HiGHS failed or the data "
            f"exceed its finite range {1e19:g}); expected an optimal LP"
        )
    return found.point, found.upper


def certify_infeasible(qp: QP) -> bool:
    """True iff ``{u : A u >= c, lower <= u <= upper}`` is proved empty beyond PRIMAL_TOL.

    Independent of every QP backend: zero rows -> only an empty box; one row, or two rows
    in a finite box -> closed form (exact, by LP duality); more rows -> the dual of the
    HiGHS LP of :func:`least_violation` checked as a Farkas bound in the QP's own data.
    Infeasible means that proved lower bound (less round-off) exceeds :data:`PRIMAL_TOL`.

    Raises:
        QPError: the data are not finite (:func:`data_fault`): nothing can be certified.
    """
    return least_violation_bracket(qp).lower > PRIMAL_TOL


def min_worst_violation(qp: QP, checked: bool = False) -> float:
    """Least worst scaled row violation over the box (``inf`` if the box is empty): the
    closed form, or the best LP point's violation (:func:`least_violation_bracket`'s value).

    ``checked=True``: the caller has dropped the switched-off rows and :func:`data_fault`
    passed (verification, which has done both).

    Raises:
        QPError: NaN/inf in H, q, A or c, or a NaN bound.
    """
    return least_violation_bracket(qp, checked).value


def closest_least_violation(qp: QP, least: float | None = None) -> tuple[np.ndarray, float]:
    """Among the least-violating bounded inputs, the one minimising the QP objective.

    This is the documented fallback input of the safety filters when their QP is
    infeasible: it violates the rows as little as the bounds allow (in the scaled
    worst-case sense) and otherwise stays as close to the nominal input as the QP says.
    Finds the least violation s_star (closed form for one row, or two rows in a finite
    box; else the LP of :func:`least_violation`), then solves the QP with each row relaxed
    to ``A_i u >= c_i - (s_star + margin) s_i`` with DAQP at a tight primal tolerance.

    Args:
        least: the least violation s_star when the caller has it already (a verified
            infeasibility claim's :attr:`QPSolution.least_violation`); found here if None.

    Returns:
        u: (n,) inside the box exactly.
        s_star: worst scaled row violation of ``u``; equals the LP optimum up to
            PRIMAL_TOL (the relaxation margin plus DAQP's tolerance).
    """
    if np.any(qp.lower > qp.upper):
        raise VerificationError("the box is empty (lower > upper); nothing can be bounded")
    qp = drop_vacuous_rows(qp)  # same point dimension: only rows go
    _require_finite(qp)
    # With a closed-form optimum the LP point is needed only if the relaxed QP fails.
    s_lv = least if least is not None and math.isfinite(least) else None
    if s_lv is None:
        closed = _closed_form_bracket(qp)
        s_lv = None if closed is None else closed.value
    u_lv = None
    if s_lv is None:
        u_lv, s_lv = least_violation(qp)
    scale = row_scales(qp.A)
    # The margin absorbs the round-off of the LP point so the relaxed QP is feasible.
    margin = 1e-9 * (1.0 + s_lv)
    relaxed = QP(qp.H, qp.q, qp.A, qp.c - (s_lv + margin) * scale, qp.lower, qp.upper, qp.row_names)
    raw = solve_daqp(relaxed, primal_tol=1e-10)
    if raw.flag is not RawFlag.OPTIMAL or raw.u is None or not np.isfinite(raw.u).all():
        # expected, not alarming: the least-violating set is often a single point, which
        # DAQP may call infeasible; the LP point is then the answer (debug, not warning,
        # so that studies with thousands of such steps keep a readable log)
        log.debug("relaxed QP not solved (%s); falling back to the LP point", raw.message)
        return least_violation(qp) if u_lv is None else (u_lv, s_lv)
    # Clipped, then measured: a point DAQP left outside the box (at data of 1e8 its
    # round-off exceeds any absolute threshold) is judged by what is returned.
    u = np.clip(raw.u, qp.lower, qp.upper)
    s = _row_violation(qp, u, scale)
    # the exact point on DAQP's working set (the sliver makes DAQP's own point depend on
    # its build by ~1e-9; the exported C polishes alike), where it is no worse
    polished = None if raw.lam is None else polish_working_set(relaxed, raw.u, raw.lam)
    if polished is not None:
        u_p = np.clip(polished, qp.lower, qp.upper)
        s_p = _row_violation(qp, u_p, scale)
        if s_p <= s_lv + PRIMAL_TOL * max(1.0, s_lv):
            u, s = u_p, s_p
    if s > s_lv + PRIMAL_TOL * max(1.0, s_lv):  # relative: violations can be huge
        log.debug("relaxed QP point violates by %.3e > LP %.3e; using the LP point", s, s_lv)
        return least_violation(qp) if u_lv is None else (u_lv, s_lv)
    return u, s


def _row_violation(qp: QP, u: np.ndarray, scale: np.ndarray) -> float:
    """Worst scaled row violation of u, ignoring the box (callers put u in the box)."""
    if qp.k == 0:
        return 0.0
    return max(0.0, float(((qp.c - qp.A @ u) / scale).max()))
