"""Remark 2: restore b_F > 0 by scaling the class-K terms of the HOCBF (eqs. 30-31).

Eq. (30) scales alpha_m by delta_m > 1, which raises b_F by (delta_m - 1) alpha_m(psi_{m-1})
when psi_{m-1} > 0. When that cannot help (psi_{m-1} <= 0), eq. (31) scales an inner
alpha_i by delta_i > 1 if d/dt alpha_i(psi_{i-1}) > 0 and by 0 < delta_i < 1 otherwise.
The paper gives no magnitude for delta: we try powers of two (2, 4, ..., 2^10, or their
inverses) and keep the first that brings b_F above the tolerance.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hocbf.core.barrier import HOCBF

MAX_DOUBLINGS = 10


def remark2_delta(
    b_F_of: Callable[[np.ndarray], float], source: HOCBF, x: np.ndarray, tol: float
) -> np.ndarray:
    """The scalings delta (m,) that make b_F > tol, or the best tried if none does."""
    m = source.relative_degree
    psi = source.psi(x)
    best = np.ones(m)
    best_value = b_F_of(best)
    candidates: list[tuple[int, float]] = []
    if source.alphas[m - 1](psi[m - 1]) > 0:
        candidates.append((m - 1, 2.0))
    for i in range(m - 1, 0, -1):  # eq. (31), psi index i-1, alpha index i (0-based i-1)
        alpha = source.alphas[i - 1]
        Lf_psi = psi[i] - alpha(psi[i - 1])  # psi_i = L_f psi_{i-1} + alpha_i(psi_{i-1})
        rate = float(alpha.derivative(psi[i - 1])) * Lf_psi
        candidates.append((i - 1, 2.0 if rate > 0 else 0.5))
    for index, factor in candidates:
        for k in range(1, MAX_DOUBLINGS + 1):
            delta = np.ones(m)
            delta[index] = factor**k
            value = b_F_of(delta)
            if value > best_value:
                best, best_value = delta, value
            if value > tol:
                return delta
    return best
