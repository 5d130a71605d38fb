"""Independent statements of the least feasibility gain (issue 14): the LP in (u, k) with
scipy's linprog, and a vectorised vertex enumeration of max Lg.u over box and row.

Also reads a batch of states through a filter's step Function (mapped), returning each
state's two QP rows and diagnostics, so the oracles see exactly the QP the filter holds.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.optimize import linprog


def step_rows(flt, xs: np.ndarray, t: float = 0.0) -> dict[str, np.ndarray]:
    """(N, .) arrays: a, c (HOCBF row), g, d (feasibility row g.u >= d) and every diag."""
    fn = flt.step_function
    n, q = xs.shape
    lo, hi = flt.bounds.at(t)
    N = len(xs)
    args = [
        np.full((1, N), t), xs.T, np.zeros((len(lo), N)), np.tile(lo[:, None], N),
        np.tile(hi[:, None], N), np.zeros((len(lo), N)), np.zeros((len(lo), N)),
        np.zeros((0, N)), np.tile(np.array([[s] for s in flt.settings.values()]), N),
    ]  # fmt: skip
    out = fn.map(N)(*args)
    nq = len(lo)
    At = np.asarray(out[2]).reshape(nq, -1, N, order="F")  # (q, k, N): k columns per call
    blower = np.asarray(out[3])  # (q + k, N)
    diag = np.asarray(out[8])
    rows = {"a": At[:, 0, :].T, "c": blower[nq], "g": At[:, 1, :].T, "d": blower[nq + 1]}
    rows["diag"] = {k: diag[s].T.squeeze() for k, s in flt.diagnostics.items()}
    rows["lower"], rows["upper"] = lo, hi
    return rows


def max_over_box_and_row(g, a, c, lower, upper) -> np.ndarray:
    """(N,) max g.u over {lower <= u <= upper, a.u >= c}, -inf where empty, by enumerating
    the polytope's vertices: box corners on the row's side and the row's crossings of box
    edges. g, a: (N, q); c: (N,)."""
    N, q = a.shape
    best = np.full(N, -np.inf)
    corners = np.array(list(itertools.product(*zip(lower, upper, strict=True))))  # (2^q, q)
    for v in corners:
        ok = a @ v >= c - 1e-12 * (1 + np.abs(c))
        best = np.where(ok, np.maximum(best, g @ v), best)
    for i in range(q):  # edges along axis i: the other coordinates at corners
        others = [j for j in range(q) if j != i]
        for rest in itertools.product(*((lower[j], upper[j]) for j in others)):
            v = np.zeros((N, q))
            v[:, others] = rest
            with np.errstate(divide="ignore", invalid="ignore"):
                ui = (c - (a[:, others] * np.array(rest)).sum(axis=1)) / a[:, i]
            v[:, i] = ui
            ok = np.isfinite(ui) & (ui >= lower[i]) & (ui <= upper[i])
            best = np.where(ok, np.maximum(best, (g * v).sum(axis=1)), best)
    return best


def least_k_linprog(a, c, g_u, g_k, d0, k_min, lower, upper) -> float:
    """min k over (u, k): a.u >= c, g_u.u + g_k k >= d0, k >= k_min, u in the box.
    Returns +inf when infeasible (HiGHS), raises on any other failure."""
    q = len(a)
    A_ub = -np.array([[*a, 0.0], [*g_u, g_k]])
    b_ub = -np.array([c, d0])
    res = linprog(
        np.r_[np.zeros(q), 1.0], A_ub=A_ub, b_ub=b_ub,
        bounds=[*zip(lower, upper, strict=True), (k_min, None)], method="highs",
    )  # fmt: skip
    if res.status == 2:
        return np.inf
    if res.status != 0:
        raise RuntimeError(f"linprog failed: {res.message}")
    return float(res.x[-1])
