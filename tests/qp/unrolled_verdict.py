"""hocbf.qp.measure's verdict as main stated it before issue 22 (one expression per row,
unrolled), kept as the reference the whole-vector forms must equal bit for bit."""

from typing import Any

import casadi as ca

from hocbf.qp.measure import KKT_TOL
from hocbf.qp.problem import ROW_NORM_FLOOR
from hocbf.qp.verify import PRIMAL_TOL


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


def row_scale(a: ca.SX) -> ca.SX:
    """The scale of a row a (1, nz) or (nz,): ``||a||_inf`` where that is at least
    ROW_NORM_FLOOR, else 1 -- :func:`hocbf.qp.problem.row_scales` (NumPy) and
    ``hocbf_row_scale`` (C) in CasADi. Exactly 1 for a row at unit inf-norm."""
    norm = ca.mmax(ca.fabs(a))
    return ca.if_else(norm >= ROW_NORM_FLOOR, norm, 1.0)


def row_violation(A: ca.SX, c: ca.SX, z: ca.SX) -> ca.SX:
    """qp.verify._row_violation: ``max(0, max_i (c_i - a_i z) / s_i)`` (box ignored;
    switched-off rows give -inf, so they never count)."""
    worst = ca.SX(0.0)
    for i in range(A.shape[0]):
        worst = ca.fmax(worst, (c[i] - ca.dot(A[i, :].T, z)) / row_scale(A[i, :]))
    return worst
