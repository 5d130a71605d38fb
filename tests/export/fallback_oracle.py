"""NumPy oracle of the C export's documented bounded fallback (hocbf/export header)."""

from __future__ import annotations

import numpy as np


def c_fallback(out: list[np.ndarray], q: int) -> np.ndarray:
    """u (q,): the best of z_0 = (clip(u_pass), box point nearest 0 for w) and each live
    row's box vertex maximising it, by worst scaled row violation (ties: lower index)."""
    H, _, At, blower, bupper, _, u_pass = out[:7]
    nz = H.shape[0]
    lo, hi = blower.reshape(-1)[:nz], bupper.reshape(-1)[:nz]
    A, c = At.T, blower.reshape(-1)[nz:]
    scale = np.maximum(1.0, np.abs(A).max(axis=1))
    base = np.zeros(nz)
    up = u_pass.reshape(-1)
    base[:q] = np.where(np.isfinite(up), up, 0.0)
    base = np.clip(base, lo, hi)

    def violation(z):
        return max(0.0, float(((c - A @ z) / scale).max()))

    best_z, best = base, violation(base)
    for i in range(A.shape[0]):
        if c[i] == -np.inf:
            continue
        z = base.copy()
        pos = (A[i] > 0) & np.isfinite(hi)
        neg = (A[i] < 0) & np.isfinite(lo)
        z[pos], z[neg] = hi[pos], lo[neg]
        v = violation(z)
        if v < best:
            best_z, best = z, v
    return best_z[:q]
