"""Remark 2: restore b_F > 0 by scaling the class-K terms of the HOCBF (eqs. 30-31).

Eq. (30) scales alpha_m by delta_m > 1, which raises b_F by (delta_m - 1) alpha_m(psi_{m-1})
when psi_{m-1} > 0. When that cannot help (psi_{m-1} <= 0), eq. (31) scales an inner
alpha_i by delta_i > 1 if d/dt alpha_i(psi_{i-1}) > 0 and by 0 < delta_i < 1 otherwise.
The paper gives no magnitude for delta: we try powers of two (2, 4, ..., 2^10, or their
inverses) in that order and keep the first that brings b_F above the tolerance, else the
best tried. The search is unrolled into a graph: every candidate is evaluated and the
choice made with if_else, the same choice a loop would make. The step evaluates that graph
only where Remark 2 fires (QPBuilder.lazy, a conditional call), so a step whose b_F are
all above the tolerance costs one b_F per barrier instead of all 10 m + 1.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca

from hocbf.core.barrier import HOCBF

MAX_DOUBLINGS = 10


def remark2_fired(base: ca.SX, tol: ca.SX) -> ca.SX:
    """1 where Remark 2 fires: b_F(ones) = ``base`` <= tol, or NaN (``not b_F > tol``)."""
    return ca.logic_not(base > tol)


def remark2_delta_expr(
    b_F_of: Callable[[ca.SX], ca.SX], source: HOCBF, psi: ca.SX, tol: ca.SX
) -> tuple[ca.SX, ca.SX]:
    """(delta (m,), fired): the scalings Remark 2 picks, ones unless b_F(ones) <= tol
    (every candidate evaluated; a step evaluates :func:`remark2_search` only where it
    fires, filters/feasibility_filter.py).

    Args:
        b_F_of: delta (m,) -> b_F at the step's state with those scalings.
        source: the HOCBF b_F is derived from. psi: its (m,) chain at delta = ones.
        tol: Remark 2 fires when b_F <= tol (NaN fires too: ``not b_F > tol``).
    """
    ones = ca.DM.ones(source.relative_degree)
    base = b_F_of(ones)
    fired = remark2_fired(base, tol)
    return ca.if_else(fired, remark2_search(b_F_of, source, psi, tol, base), ones), fired


def remark2_search(
    b_F_of: Callable[[ca.SX], ca.SX], source: HOCBF, psi: ca.SX, tol: ca.SX, base: ca.SX
) -> ca.SX:
    """The scalings of eqs. (30)-(31) tried in order: the first with b_F > tol, else the
    best tried (``base``: b_F at ones; arguments as :func:`remark2_delta_expr`)."""
    m = source.relative_degree
    ones = ca.DM.ones(m)
    best, best_value = ca.SX(ones), base
    chosen, found = ca.SX(ones), ca.SX(0.0)
    alpha_last = source.alphas[m - 1](psi[m - 1])
    candidates: list[tuple[int, ca.SX, ca.SX]] = [(m - 1, ca.SX(2.0), alpha_last > 0)]
    for i in range(m - 1, 0, -1):  # eq. (31), psi index i-1, alpha index i (0-based i-1)
        alpha = source.alphas[i - 1]
        Lf_psi = psi[i] - alpha(psi[i - 1])  # psi_i = L_f psi_{i-1} + alpha_i(psi_{i-1})
        rate = alpha.derivative(psi[i - 1]) * Lf_psi
        candidates.append((i - 1, ca.if_else(rate > 0, 2.0, 0.5), ca.SX(1.0)))
    for index, factor, valid in candidates:
        for k in range(1, MAX_DOUBLINGS + 1):
            delta = ca.SX(ones)
            delta[index] = factor**k
            value = b_F_of(delta)  # candidates share their delta-free terms (cse)
            open_ = ca.logic_and(valid, ca.logic_not(found))
            better = ca.logic_and(open_, value > best_value)
            best = ca.if_else(better, delta, best)
            best_value = ca.if_else(better, value, best_value)
            hit = ca.logic_and(open_, value > tol)
            chosen = ca.if_else(hit, delta, chosen)
            found = ca.logic_or(found, hit)
    return ca.if_else(found, chosen, best)
