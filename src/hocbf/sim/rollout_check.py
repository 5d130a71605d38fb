"""Checks of a compiled chunk's QP answers, and the per-step info table of a rollout.

Inside the compiled loop no solver flag is available, so every step's answer is verified
afterwards in NumPy from the row data the step Function also returns: the point must pass
:func:`hocbf.qp.residual`'s measure (worst scaled violation <= PRIMAL_TOL) and the KKT
conditions of ``min 1/2 |u|^2 - u_nom.u  s.t.  A u >= c, lower <= u <= upper`` must hold
with CasADi's multipliers (stationarity, dual signs, complementarity). Together they
certify the unique optimum, independently of what the solver claimed.
"""

from __future__ import annotations

import enum
from typing import Any

import numpy as np

from hocbf.qp import PRIMAL_TOL
from hocbf.qp.problem import ROW_NORM_FLOOR

# Stationarity of the identity-Hessian QP, relative to the size of its terms; DAQP's
# active-set answers meet it to ~1e-15, the tolerance only absorbs round-off.
KKT_TOL = 1e-9


def chunk_residuals(
    A: np.ndarray, c: np.ndarray, u: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """(L,) worst scaled violation of u (L, q) per step, as :func:`hocbf.qp.residual`.

    A (L, k, q), c (L, k) (rows at -inf are switched off), lower/upper (L, q).
    """
    with np.errstate(invalid="ignore"):
        box = np.maximum(lower - u, u - upper).max(axis=1, initial=-np.inf)
        worst = np.maximum(0.0, box)
        if A.shape[1]:
            scale = np.maximum(ROW_NORM_FLOOR, np.abs(A).max(axis=2))
            gap = (c - np.einsum("lkq,lq->lk", A, u)) / scale
            worst = np.maximum(worst, gap.max(axis=1))
    return np.where(np.isfinite(u).all(axis=1), worst, np.inf)


def chunk_kkt_ok(
    H: np.ndarray,
    f: np.ndarray,
    A: np.ndarray,
    c: np.ndarray,
    z: np.ndarray,
    lam_a: np.ndarray,
    lam_x: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
) -> np.ndarray:
    """(L,) True where (z, lam) satisfy the KKT conditions (CasADi's sign convention) of
    ``min 1/2 z'Hz + f'z  s.t.  A z >= c, lower <= z <= upper``.

    CasADi: H z + f + A' lam_a + lam_x = 0, lam_a <= 0 for rows ``A z >= c``,
    lam_x < 0 at an active lower bound and > 0 at an active upper bound.
    H (L, nz, nz), f (L, nz), A (L, k, nz), c (L, k), z (L, nz).
    """
    Hz = np.einsum("lij,lj->li", H, z)
    row_force = np.einsum("lkq,lk->lq", A, lam_a)
    size = np.maximum.reduce(
        [np.ones(len(z)), np.abs(f).max(1), np.abs(Hz).max(1), np.abs(row_force).max(1),
         np.abs(lam_x).max(1)]
    )  # fmt: skip
    stationary = np.abs(Hz + f + row_force + lam_x).max(axis=1) <= KKT_TOL * size
    dual_tol = KKT_TOL * size[:, None]
    with np.errstate(invalid="ignore"):
        ok = stationary & (lam_a <= dual_tol).all(axis=1)
        if A.shape[1]:
            scale = np.maximum(ROW_NORM_FLOOR, np.abs(A).max(axis=2))
            slack = (np.einsum("lkq,lq->lk", A, z) - c) / scale
            ok &= ((lam_a >= -dual_tol) | (slack <= PRIMAL_TOL)).all(axis=1)
        ok &= ((lam_x >= -dual_tol) | (z - lower <= PRIMAL_TOL)).all(axis=1)
        ok &= ((lam_x <= dual_tol) | (upper - z <= PRIMAL_TOL)).all(axis=1)
    return ok & np.isfinite(lam_a).all(axis=1) & np.isfinite(lam_x).all(axis=1)


class InfoTable:
    """Per-step diagnostics of N steps, filled by chunks and by single steps in time order.

    ``finish`` gives what :func:`hocbf.sim.simulate.stack_info` gives for the same
    per-step dicts: one array per key seen, absent steps filled with NaN, "" or False.
    """

    def __init__(self, n_steps: int) -> None:
        self.n = n_steps
        self._cols: dict[str, np.ndarray] = {}
        self._kind: dict[str, str] = {}

    def _column(self, key: str, sample: Any) -> np.ndarray:
        col = self._cols.get(key)
        if col is None:
            shape = np.shape(sample)
            if isinstance(sample, enum.Enum):
                kind, col = "object", np.full(self.n, None, dtype=object)
            elif isinstance(sample, str) or (
                isinstance(sample, np.ndarray) and sample.dtype.kind in "UO"
            ):
                kind, col = "str", np.full((self.n, *shape), "", dtype=object)
            elif isinstance(sample, (bool, np.bool_)) or (
                isinstance(sample, np.ndarray) and sample.dtype == bool
            ):
                kind, col = "bool", np.zeros((self.n, *shape), dtype=bool)
            else:
                kind, col = "float", np.full((self.n, *shape), np.nan)
            self._cols[key], self._kind[key] = col, kind
        return col

    def put_rows(self, key: str, start: int, values: np.ndarray, present: np.ndarray) -> None:
        """Rows start.. of ``key`` from a chunk; only rows where ``present`` are written."""
        if not present.any():
            return
        col = self._column(key, values[int(np.argmax(present))])
        if present.all():  # the usual case: a contiguous block, no index arrays
            col[start : start + len(present)] = values
            return
        idx = start + np.flatnonzero(present)
        col[idx] = values[present]

    def put_step(self, k: int, info: dict[str, Any]) -> None:
        for key, value in info.items():
            if value is None:
                continue
            self._column(key, value)[k] = value

    def finish(self) -> dict[str, np.ndarray]:
        out = {}
        for key, col in self._cols.items():
            out[key] = col.astype(str) if self._kind[key] == "str" else col
        return out
