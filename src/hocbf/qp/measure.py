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

from hocbf.qp.problem import ROW_NORM_FLOOR
from hocbf.qp.verify import PRIMAL_TOL

KKT_TOL = 1e-9
"""Stationarity and dual-sign tolerance of :func:`kkt_holds`, relative to the size of the
terms (``max(1, |f|, |H z|, |A' lam_a|, |lam_x|)``); DAQP's active-set answers meet it to
~1e-15, the tolerance only absorbs round-off."""

LOOP_ROWS = 32
"""Rows from which compiled code takes the verdict's MX form (whole-vector loops: its C
does not grow with the rows) rather than the unrolled SX form (faster per step: on the
arm's QP (55) rollout the MX form cost about 20 %). Both give the same values."""


def finite(*exprs: Any) -> Any:
    """1 when the sum of every entry of ``exprs`` is finite (so is each entry), else 0.

    One sum, one test (cheap in CasADi's VM): a NaN or an infinite entry makes it NaN or
    infinite; an overflow of finite entries (|sum| > 1.8e308) also reads 0, which callers
    treat as "not verified here": the step then goes to the general path, which decides.
    """
    parts = [ca.densify(ca.vec(e)) for e in exprs if e.numel()]  # dense: a plain dot in C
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


def _like(x: Any, value: float) -> Any:
    """The constant ``value`` in ``x``'s symbolic type (SX or MX)."""
    return ca.MX(value) if isinstance(x, ca.MX) else ca.SX(value)


def _rows_times(A: Any, z: Any) -> Any:
    """``A z`` (k,) as ``(z' A')'``: for A = At' the MX product then reads At as it is
    (no transposed copy); each entry the same sum of products as ``A z``."""
    return ca.mtimes(z.T, A.T).T


def worst_violation(A: Any, c: Any, z: Any, lower: Any = None, upper: Any = None) -> Any:
    """qp.verify's measure of ``z`` for rows at unit inf-norm: ``max(0, max_j box
    violation, max_i c_i - a_i z)``. A (k, nz), c (k,), z (nz,), SX or MX; lower/upper
    (nz,) or None for no box (e.g. the plain rows of a softened QP).

    Stated on whole vectors (one fmax chain over ``[0, box terms, row terms]`` in that
    order), so an MX form is a few loops whatever k. The fmax chain drops NaN: pair it
    with :func:`data_ok` (as :func:`verdict_function` does) wherever the data may be
    non-finite.
    """
    terms = [_like(z, 0.0)]
    if lower is not None:
        terms.append(ca.fmax(lower - z, z - upper))
    if A.shape[0]:
        terms.append(c - _rows_times(A, z))
    return ca.mmax(ca.vertcat(*terms))


def data_ok(H: Any, f: Any, A: Any, c: Any, lower: Any, upper: Any) -> Any:
    """1 when the QP data can be verified (qp.verify.data_fault finds nothing): H, f, A
    finite; each c_i finite or -inf on a zero row (switched off); every box side an
    interval with lower < +inf, upper > -inf and lower <= upper (a NaN bound fails).
    Finiteness is one sum (:func:`finite`, over A' column by column: the layout the
    steps hand over, At). SX or MX, on whole vectors."""
    parts = [H, f, A.T]
    if A.shape[0]:
        # c_i = -inf counts as 0 on a zero row (switched off), as inf on any other
        zero_row = ca.sum1(ca.fabs(A.T)).T == 0
        parts.append(ca.if_else(c == -ca.inf, ca.if_else(zero_row, 0, ca.inf), c))
    box = [ca.logic_and(lower <= upper, lower < ca.inf), upper > -ca.inf]
    return ca.mmin(ca.vertcat(finite(*parts), *box))


def kkt_holds(H: Any, f: Any, A: Any, c: Any, z: Any, lam_a: Any, lam_x: Any, lower: Any,
              upper: Any) -> Any:  # fmt: skip
    """1 where (z, lam) satisfy the KKT conditions of ``min 1/2 z'Hz + f'z  s.t.
    A z >= c (rows at unit inf-norm), lower <= z <= upper``, in CasADi's (and DAQP's) sign
    convention: ``H z + f + A' lam_a + lam_x = 0``, ``lam_a <= 0``, ``lam_a = 0`` unless
    the row is active (slack ``a_i z - c_i <= PRIMAL_TOL``), ``lam_x < 0`` only at an
    active lower bound, ``> 0`` only at an active upper bound; the multipliers finite.
    SX or MX, on whole vectors.

    With the residual this certifies the unique optimum (H positive definite)."""
    Hz = ca.mtimes(H, z)
    force = ca.mtimes(A.T, lam_a) if A.shape[0] else type(z).zeros(z.shape)
    terms = [_like(z, 1.0)] + [ca.mmax(ca.fabs(v)) for v in (f, Hz, force, lam_x)]
    tol = KKT_TOL * ca.mmax(ca.vertcat(*terms))
    ok = [ca.mmax(ca.fabs(Hz + f + force + lam_x)) <= tol, finite(lam_a, lam_x)]
    if A.shape[0]:
        slack = _rows_times(A, z) - c
        ok += [lam_a <= tol, ca.logic_or(lam_a >= -tol, slack <= PRIMAL_TOL)]
    ok.append(ca.logic_or(lam_x >= -tol, z - lower <= PRIMAL_TOL))
    ok.append(ca.logic_or(lam_x <= tol, upper - z <= PRIMAL_TOL))
    flags = ca.vertcat(*ok)  # each 0 or 1: all hold where their (exact) sum is their count
    return ca.sum1(flags) == flags.numel()


def verdict_function(nz: int, k: int, hessian: Any = None, symbols: Any = ca.SX) -> ca.Function:
    """(H (nz, nz), f (nz,), At (nz, k), blower (nz + k,), bupper (nz + k,), z, lam_a (k,),
    lam_x (nz,)) -> (residual, verified); without the H input when ``hessian`` (a constant
    (nz, nz) array, e.g. a filter's) is given: then its products fold into the graph (a
    third of the instructions for an identity H, which counts in CasADi's VM).

    residual: :func:`worst_violation` of z (inf when z or the data are not finite);
    verified: 1 when the data pass :func:`data_ok`, z is finite, residual <= PRIMAL_TOL
    and :func:`kkt_holds`; 0 otherwise.

    ``symbols``: ``ca.SX`` (one instruction list, a few dozen instructions per row: the
    VM's and the SX steps' form) or ``ca.MX``: the same operations on whole vectors, each a
    loop in generated C, so the C does not grow with k (gcc's time on the SX form's
    straight-line code grows faster than k). Both give the same values
    (tests/qp/test_qp_verdict_forms.py).
    """
    # a constant H without its structural zeros: MX products skip them, as SX folds them
    H = symbols.sym("H", nz, nz) if hessian is None else symbols(ca.sparsify(ca.DM(hessian)))
    f = symbols.sym("f", nz)
    At, z = symbols.sym("At", nz, k), symbols.sym("z", nz)
    lo, hi = symbols.sym("blower", nz + k), symbols.sym("bupper", nz + k)
    lam_a, lam_x = symbols.sym("lam_a", k), symbols.sym("lam_x", nz)
    A, c, lower, upper = At.T, lo[nz:], lo[:nz], hi[:nz]
    usable = ca.logic_and(data_ok(H, f, A, c, lower, upper), finite(z))
    residual = ca.if_else(usable, worst_violation(A, c, z, lower, upper), ca.inf)
    kkt = kkt_holds(H, f, A, c, z, lam_a, lam_x, lower, upper)
    verified = ca.logic_and(ca.logic_and(usable, residual <= PRIMAL_TOL), kkt)
    inputs = [f, At, lo, hi, z, lam_a, lam_x]
    names = ["f", "At", "blower", "bupper", "z", "lam_a", "lam_x"]
    if hessian is None:
        inputs, names = [H, *inputs], ["H", *names]
    options = {"cse": True} if symbols is ca.MX else {}  # e.g. A z, used twice
    return ca.Function("qp_verdict", inputs, [residual, verified], names,
                       ["residual", "verified"], options)  # fmt: skip


def row_violation(A: Any, c: Any, z: Any) -> Any:
    """qp.verify._row_violation: ``max(0, max_i (c_i - a_i z) / s_i)`` (box ignored;
    switched-off rows give -inf, so they never count). SX or MX, on whole vectors: the
    row scales are one fmax chain over the columns (:func:`row_scale` row by row)."""
    if not A.shape[0]:
        return _like(z, 0.0)
    At = A.T  # for A = At' (the steps' layout) its rows, without a transposed copy
    norm = ca.fabs(At[0, :].T)
    for j in range(1, A.shape[1]):
        norm = ca.fmax(norm, ca.fabs(At[j, :].T))
    scale = ca.if_else(norm >= ROW_NORM_FLOOR, norm, 1.0)
    return ca.mmax(ca.vertcat(_like(z, 0.0), (c - _rows_times(A, z)) / scale))


def violation_function(nz: int, k: int, symbols: Any = ca.SX) -> ca.Function:
    """(At (nz, k), blower (nz + k,), z (nz,)) -> :func:`row_violation` of z, in SX or MX
    (as :func:`verdict_function`)."""
    At, lo, z = symbols.sym("At", nz, k), symbols.sym("blower", nz + k), symbols.sym("z", nz)
    options = {"cse": True} if symbols is ca.MX else {}
    return ca.Function("qp_row_violation", [At, lo, z], [row_violation(At.T, lo[nz:], z)],
                       ["At", "blower", "z"], ["violation"], options)  # fmt: skip
