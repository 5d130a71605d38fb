"""The violation measure and the KKT check of hocbf.qp, stated once with CasADi.

:mod:`hocbf.qp.verify` defines the measure in NumPy for any QP (rows divided by their
:func:`row_scale`, ``||a_i||_inf``, or 1 for a zero row). Compiled code states the rows
divided by it already (``a_i / s_i``, ``c_i / s_i``: the filters' step Functions and
:class:`hocbf.qp.fast.PreparedQP`); the scale of such a row is exactly 1, so there the
measure needs no further scaling. This
module is its one symbolic form: :func:`verdict_function` (the data check, the residual
and the KKT check) is the one rule by which DAQP's answer is trusted, in the numeric step
(:class:`hocbf.qp.fast.PreparedQP`) and inside the compiled rollout's step
(:mod:`hocbf.sim.compiled_step`), from the QP data -- independently of what the solver
claimed.

Layout (DAQP's): z (nz,), ``A`` (k, nz) given as ``At`` (nz, k), ``blower = [lower; c]``,
``bupper = [upper; ...]`` (only the first nz entries are read). A row ``0 z >= -inf`` is
switched off (vacuous, as :func:`hocbf.qp.problem.drop_vacuous_rows` leaves it out); a
row with c = -inf and a non-zero a is non-finite data.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from hocbf.qp.certificate import gamma
from hocbf.qp.problem import ROW_NORM_FLOOR
from hocbf.qp.verify import PRIMAL_TOL

KKT_TOL = 1e-9
"""Stationarity and dual-sign tolerance of :func:`kkt_holds`, relative to the size of the
terms (``max(1, |f|, |H z|, |A' lam_a|, |lam_x|)``); DAQP's active-set answers meet it to
~1e-15, the tolerance only absorbs round-off."""


def finite(*exprs: Any) -> Any:
    """1 when the sum of every entry of ``exprs`` is finite (so is each entry), else 0.

    One sum, one test (cheap in CasADi's VM): a NaN or an infinite entry makes it NaN or
    infinite; an overflow of finite entries (|sum| > 1.8e308) also reads 0, which callers
    treat as "not verified here": the step then goes to the general path, which decides.
    """
    parts = [ca.vec(e) for e in exprs if e.numel()]
    if not parts:
        return 1.0
    return ca.fabs(ca.sum1(ca.vertcat(*parts))) < ca.inf


def row_scale(a: ca.SX) -> ca.SX:
    """The scale of a row a (1, nz) or (nz,): ``||a||_inf`` where that is at least
    ROW_NORM_FLOOR, else 1 -- :func:`hocbf.qp.problem.row_scales` (NumPy) and
    ``hocbf_row_scale`` (C) in CasADi. Exactly 1 for a row at unit inf-norm."""
    norm = ca.mmax(ca.fabs(a))
    return ca.if_else(norm >= ROW_NORM_FLOOR, norm, 1.0)


def unit_rows(A: ca.SX, c: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Rows of ``A`` (k, nz) and ``c`` (k,) divided by their :func:`row_scale`."""
    rows, rhs = [], []
    for i in range(A.shape[0]):
        scale = row_scale(A[i, :])
        rows.append(A[i, :] / scale)
        rhs.append(c[i] / scale)
    if not rows:
        return ca.SX(0, A.shape[1]), ca.SX(0, 1)
    return ca.vertcat(*rows), ca.vertcat(*rhs)


def worst_violation(A: ca.SX, c: ca.SX, z: ca.SX, lower: Any = None, upper: Any = None) -> ca.SX:
    """qp.verify's measure of ``z`` for rows at unit inf-norm: ``max(0, max_j box
    violation, max_i c_i - a_i z)``. A (k, nz) SX, c (k,), z (nz,); lower/upper (nz,) or
    None for no box (e.g. the plain rows of a softened QP).

    The fmax chain drops NaN: pair it with :func:`data_ok` (as :func:`verdict_function`
    does) wherever the data may be non-finite.
    """
    worst = ca.SX(0.0)
    if lower is not None:
        for j in range(z.numel()):
            worst = ca.fmax(worst, ca.fmax(lower[j] - z[j], z[j] - upper[j]))
    for i in range(A.shape[0]):
        worst = ca.fmax(worst, c[i] - ca.dot(A[i, :].T, z))
    return worst


def data_ok(H: ca.SX, f: ca.SX, A: ca.SX, c: ca.SX, lower: ca.SX, upper: ca.SX) -> ca.SX:
    """1 when the QP data can be verified (qp.verify.data_fault finds nothing): H, f, A
    finite; each c_i finite or -inf on a zero row (switched off); every box side an
    interval with lower < +inf, upper > -inf and lower <= upper (a NaN bound fails).
    Finiteness is one sum (:func:`finite`)."""
    # c_i = -inf counts as 0 on a zero row (switched off), as inf on any other
    rhs = [
        ca.if_else(c[i] == -ca.inf, ca.if_else(ca.sum1(ca.fabs(A[i, :].T)) == 0, 0, ca.inf), c[i])
        for i in range(A.shape[0])
    ]
    ok = [finite(H, f, A, *rhs)]
    for j in range(lower.numel()):
        ok.append(ca.logic_and(lower[j] <= upper[j], lower[j] < ca.inf))
        ok.append(upper[j] > -ca.inf)
    return ca.mmin(ca.vertcat(*ok))


def kkt_holds(
    H: ca.SX,
    f: ca.SX,
    A: ca.SX,
    c: ca.SX,
    z: ca.SX,
    lam_a: ca.SX,
    lam_x: ca.SX,
    lower: ca.SX,
    upper: ca.SX,
) -> ca.SX:
    """1 where (z, lam) satisfy the KKT conditions of ``min 1/2 z'Hz + f'z  s.t.
    A z >= c (rows at unit inf-norm), lower <= z <= upper``, in CasADi's (and DAQP's) sign
    convention: ``H z + f + A' lam_a + lam_x = 0``, ``lam_a <= 0``, ``lam_a = 0`` unless
    the row is active (slack ``a_i z - c_i <= PRIMAL_TOL``), ``lam_x < 0`` only at an
    active lower bound, ``> 0`` only at an active upper bound; the multipliers finite.

    With the residual this certifies the unique optimum (H positive definite)."""
    Hz = ca.mtimes(H, z)
    force = ca.mtimes(A.T, lam_a) if A.shape[0] else ca.SX.zeros(z.shape)
    terms = [ca.SX(1.0)]
    for v in (f, Hz, force, lam_x):
        terms.append(ca.mmax(ca.fabs(v)))
    size = ca.mmax(ca.vertcat(*terms))
    tol = KKT_TOL * size
    ok = [ca.mmax(ca.fabs(Hz + f + force + lam_x)) <= tol, finite(lam_a, lam_x)]
    for i in range(A.shape[0]):
        slack = ca.dot(A[i, :].T, z) - c[i]
        ok.append(lam_a[i] <= tol)
        ok.append(ca.logic_or(lam_a[i] >= -tol, slack <= PRIMAL_TOL))
    for j in range(z.numel()):
        ok.append(ca.logic_or(lam_x[j] >= -tol, z[j] - lower[j] <= PRIMAL_TOL))
        ok.append(ca.logic_or(lam_x[j] <= tol, upper[j] - z[j] <= PRIMAL_TOL))
    return ca.mmin(ca.vertcat(*ok))


def verdict_function(nz: int, k: int, hessian: Any = None) -> ca.Function:
    """(H (nz, nz), f (nz,), At (nz, k), blower (nz + k,), bupper (nz + k,), z, lam_a (k,),
    lam_x (nz,)) -> (residual, verified); without the H input when ``hessian`` (a constant
    (nz, nz) array, e.g. a filter's) is given: then its products fold into the graph (a
    third of the instructions for an identity H, which counts in CasADi's VM).

    residual: :func:`worst_violation` of z (inf when z or the data are not finite);
    verified: 1 when the data pass :func:`data_ok`, z is finite, residual <= PRIMAL_TOL
    and :func:`kkt_holds`; 0 otherwise.
    """
    H = ca.SX.sym("H", nz, nz) if hessian is None else ca.SX(ca.DM(hessian))
    f = ca.SX.sym("f", nz)
    At, z = ca.SX.sym("At", nz, k), ca.SX.sym("z", nz)
    lo, hi = ca.SX.sym("blower", nz + k), ca.SX.sym("bupper", nz + k)
    lam_a, lam_x = ca.SX.sym("lam_a", k), ca.SX.sym("lam_x", nz)
    A, c, lower, upper = At.T, lo[nz:], lo[:nz], hi[:nz]
    usable = ca.logic_and(data_ok(H, f, A, c, lower, upper), finite(z))
    residual = ca.if_else(usable, worst_violation(A, c, z, lower, upper), ca.inf)
    kkt = kkt_holds(H, f, A, c, z, lam_a, lam_x, lower, upper)
    verified = ca.logic_and(ca.logic_and(usable, residual <= PRIMAL_TOL), kkt)
    inputs = [f, At, lo, hi, z, lam_a, lam_x]
    names = ["f", "At", "blower", "bupper", "z", "lam_a", "lam_x"]
    if hessian is None:
        inputs, names = [H, *inputs], ["H", *names]
    return ca.Function("qp_verdict", inputs, [residual, verified], names, ["residual", "verified"])


# -- the least violation of an infeasible QP, in closed form (qp.verify's) --------------

MAX_CLOSED_FORM_ROWS = 2
"""Rows up to which :func:`least_violation_function` exists (qp.verify's closed forms:
one row; two rows in a finite box)."""


def _switched_off(A: ca.SX, c: ca.SX, i: int) -> ca.SX:
    """1 for a switched-off row ``0 z >= -inf`` (drop_vacuous_rows leaves it out)."""
    return ca.logic_and(c[i] == -ca.inf, ca.sum1(ca.fabs(A[i, :].T)) == 0)


def _one_row(a: ca.SX, c: ca.SX, scale: ca.SX, lower: ca.SX, upper: ca.SX) -> ca.SX:
    """qp.verify._one_row_least_violation: ``max(0, (c - max_box a z) / scale)``; the
    box's best reach puts each coordinate at the bound of the sign of a_j (zero entries
    contribute 0, never 0 * inf)."""
    up, down = ca.SX(0.0), ca.SX(0.0)
    for j in range(a.numel()):
        up += ca.if_else(a[j] > 0, a[j] * upper[j], 0.0)
        down += ca.if_else(a[j] < 0, a[j] * lower[j], 0.0)
    return ca.fmax(0.0, (c - (up + down)) / scale)


def _spread(lower: ca.SX, upper: ca.SX, j: int) -> ca.SX:
    """max(|lower_j|, |upper_j|) over the finite sides (qp.certificate.closed_form_margin)."""
    lo = ca.if_else(ca.fabs(lower[j]) < ca.inf, ca.fabs(lower[j]), 0.0)
    hi = ca.if_else(ca.fabs(upper[j]) < ca.inf, ca.fabs(upper[j]), 0.0)
    return ca.fmax(lo, hi)


def _margin(rows: list[tuple[ca.SX, ca.SX, ca.SX]], lower: ca.SX, upper: ca.SX) -> ca.SX:
    """qp.certificate.closed_form_margin for weights y_i on unit rows (a_i, c_i):
    ``gamma(k + n) (sum y_i |c_i| + sum_j (sum_i y_i |a_ij|) spread_j)``."""
    n = lower.numel()
    total = ca.SX(0.0)
    for y, a, c in rows:
        total += y * ca.fabs(c)
        for j in range(n):
            total += y * ca.fabs(a[j]) * _spread(lower, upper, j)
    return gamma(len(rows) + n) * total


def _two_rows(A: ca.SX, c: ca.SX, lower: ca.SX, upper: ca.SX) -> tuple[ca.SX, ca.SX]:
    """qp.verify._two_row_least_violation for unit-scaled rows A (2, n), c (2,) in a
    finite box: ``max(0, max_t g(t))``, g(t) = c_2 + t (c_1 - c_2) - max_box w(t) z with
    w(t) = A_2 + t (A_1 - A_2), over t = 0, t = 1 and the kink of each coordinate
    (w_j(t) = 0 inside (0, 1); else the candidate repeats t = 0): n + 2 candidates.
    Also the proved bound ``max_t (g(t) - margin(t))`` (qp.verify's closed-form bracket)."""
    n = A.shape[1]
    slope = A[0, :] - A[1, :]
    ts = [ca.SX(0.0), ca.SX(1.0)]
    for j in range(n):
        kink = ca.if_else(slope[j] != 0, -A[1, j] / slope[j], 0.0)
        ts.append(ca.if_else(ca.logic_and(kink > 0, kink < 1), kink, 0.0))
    values, proved = [], []
    for t in ts:
        reach = ca.SX(0.0)
        for j in range(n):
            w = A[1, j] + t * slope[j]
            reach += ca.fmax(w * lower[j], w * upper[j])
        values.append(c[1] + t * (c[0] - c[1]) - reach)
        weights = [(t, A[0, :], c[0]), (1.0 - t, A[1, :], c[1])]
        proved.append(values[-1] - _margin(weights, lower, upper))
    return ca.fmax(0.0, ca.mmax(ca.vertcat(*values))), ca.mmax(ca.vertcat(*proved))


def least_violation(A: ca.SX, c: ca.SX, lower: ca.SX, upper: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(s_lv, closed): qp.verify's least worst scaled violation over the box of the rows
    ``A z >= c`` (A (k, n), c (k,), k <= 2; switched-off rows left out), and 1 where its
    closed form holds -- every box side finite -- else 0 (s_lv is then meaningless).

    Exactly the NumPy closed forms of :func:`hocbf.qp.verify.min_worst_violation`: no row
    violates nothing, one row ``_one_row_least_violation``, two rows
    ``_two_row_least_violation`` (LP duality, n + 2 candidates). Rows are divided by their
    scale again, as qp.verify does (exact for rows at unit inf-norm). The QP is certified
    infeasible iff ``closed`` and ``s_lv > PRIMAL_TOL``.
    """
    s_lv, _, closed = least_violation_bracket(A, c, lower, upper)
    return s_lv, closed


def least_violation_bracket(
    A: ca.SX, c: ca.SX, lower: ca.SX, upper: ca.SX
) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(s_lv, proved, closed): :func:`least_violation` and the proved lower bound of
    qp.verify's closed-form bracket: the value less the round-off margin of
    :func:`hocbf.qp.certificate.closed_form_margin` (``proved > PRIMAL_TOL`` certifies).
    Where that margin is inconclusive Python re-checks the same weights exactly; the C
    loop leaves such a step to Python (not certified here)."""
    k = A.shape[0]
    if k > MAX_CLOSED_FORM_ROWS:
        raise ValueError(f"a closed form exists for at most 2 rows, got {k}")
    closed = ca.SX(1.0)
    for j in range(lower.numel()):
        closed = ca.logic_and(closed, ca.logic_and(ca.fabs(lower[j]) < ca.inf,
                                                   ca.fabs(upper[j]) < ca.inf))  # fmt: skip
    if k == 0:
        return ca.SX(0.0), ca.SX(0.0), closed
    off = [_switched_off(A, c, i) for i in range(k)]
    scale = [row_scale(A[i, :]) for i in range(k)]
    unit = [(A[i, :].T / scale[i], c[i] / scale[i]) for i in range(k)]
    one = [_one_row(A[i, :].T, c[i], scale[i], lower, upper) for i in range(k)]
    one_raw = [_one_row_raw(A[i, :].T, c[i], scale[i], lower, upper) for i in range(k)]
    one_proved = [one_raw[i] - _margin([(1.0, *unit[i])], lower, upper) for i in range(k)]
    if k == 1:
        return (ca.if_else(off[0], 0.0, one[0]), ca.if_else(off[0], -ca.inf, one_proved[0]),
                closed)  # fmt: skip
    # a switched-off row's -inf stays out of the (then unused) two-row branch
    rows = ca.vertcat(*[A[i, :] / scale[i] for i in range(2)])
    rhs = ca.vertcat(*[ca.if_else(off[i], 0.0, c[i] / scale[i]) for i in range(2)])
    two, two_proved = _two_rows(rows, rhs, lower, upper)
    s_lv = ca.if_else(off[0], ca.if_else(off[1], 0.0, one[1]), ca.if_else(off[1], one[0], two))
    proved = ca.if_else(
        off[0],
        ca.if_else(off[1], -ca.inf, one_proved[1]),
        ca.if_else(off[1], one_proved[0], two_proved),
    )
    return s_lv, proved, closed


def _one_row_raw(a: ca.SX, c: ca.SX, scale: ca.SX, lower: ca.SX, upper: ca.SX) -> ca.SX:
    """:func:`_one_row` before its max(0, .)."""
    up, down = ca.SX(0.0), ca.SX(0.0)
    for j in range(a.numel()):
        up += ca.if_else(a[j] > 0, a[j] * upper[j], 0.0)
        down += ca.if_else(a[j] < 0, a[j] * lower[j], 0.0)
    return (c - (up + down)) / scale


def least_violation_function(nz: int, k: int) -> ca.Function:
    """(At (nz, k), blower (nz + k,), bupper (nz + k,)) -> (s_lv, certified, At_unit,
    blower_relaxed): the data of qp.verify.closest_least_violation's relaxed QP.

    s_lv: :func:`least_violation`; certified: 1 iff its closed form holds and its proved
    bound (s_lv less the round-off margin, :func:`least_violation_bracket`) exceeds
    PRIMAL_TOL (the QP is certified infeasible); At_unit: the rows divided by their
    scale; blower_relaxed: ``[lower; (c_i - (s_lv + margin) s_i) / s_i]`` with
    margin = 1e-9 (1 + s_lv), i.e. the relaxed rows as solve_daqp hands them to DAQP
    (switched-off rows keep c = -inf).
    """
    At, lo, hi = ca.SX.sym("At", nz, k), ca.SX.sym("blower", nz + k), ca.SX.sym("bupper", nz + k)
    A, c, lower, upper = At.T, lo[nz:], lo[:nz], hi[:nz]
    s_lv, proved, closed = least_violation_bracket(A, c, lower, upper)
    certified = ca.logic_and(closed, proved > PRIMAL_TOL)
    margin = 1e-9 * (1.0 + s_lv)
    scale = [row_scale(A[i, :]) for i in range(k)]
    unit = [A[i, :] / scale[i] for i in range(k)]
    relaxed = [(c[i] - (s_lv + margin) * scale[i]) / scale[i] for i in range(k)]
    At_unit = ca.vertcat(*unit).T if k else ca.SX(nz, 0)
    outputs = [s_lv, certified, ca.densify(At_unit), ca.densify(ca.vertcat(lower, *relaxed))]
    names = ["s_lv", "certified", "At_unit", "blower_relaxed"]
    return ca.Function("hocbf_lv", [At, lo, hi], outputs, ["At", "blower", "bupper"], names)


def row_violation(A: ca.SX, c: ca.SX, z: ca.SX) -> ca.SX:
    """qp.verify._row_violation: ``max(0, max_i (c_i - a_i z) / s_i)`` (box ignored;
    switched-off rows give -inf, so they never count)."""
    worst = ca.SX(0.0)
    for i in range(A.shape[0]):
        worst = ca.fmax(worst, (c[i] - ca.dot(A[i, :].T, z)) / row_scale(A[i, :]))
    return worst
