"""The quadratic program every safety filter hands to a solver, and what comes back.

Sign convention of the whole library: general rows are ``A u >= c``. The flip to a
solver's own format happens only in :mod:`hocbf.qp.backends`.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hocbf.errors import BoundsError, DimensionError, HocbfError

ROW_NORM_FLOOR = 1e-12
"""Rows with ``||a_i||_inf`` below this are zero rows: the constant constraint ``0 >= c_i``,
kept in their own units (scale 1). The measure that uses it is documented in
:mod:`hocbf.qp.verify`."""


def row_scales(A: np.ndarray) -> np.ndarray:
    """(k,) scale ``s_i`` of each general row of A (k, n): ``||A_i||_inf`` where that is at
    least ROW_NORM_FLOOR, else 1 (a zero row keeps its units).

    The one row scale of the library (see :mod:`hocbf.qp.verify`): residuals divide by it,
    DAQP is handed the rows divided by it, and the filters' steps write their rows divided
    by it. It is idempotent -- a row divided by its scale has scale 1 exactly -- so rows
    written at unit inf-norm read the same to every reader, whether it divides again or
    not. The same rule is :func:`hocbf.qp.measure.row_scale` (CasADi) and
    ``hocbf_row_scale`` (C, :mod:`hocbf.runtime`).
    """
    if A.shape[0] == 0:
        return np.ones(0)
    norm = np.abs(A).max(axis=1)
    return np.where(norm >= ROW_NORM_FLOOR, norm, 1.0)


class QPError(HocbfError, ValueError):
    """QP data are malformed in a way that is not a shape or a bound (NaN, H not SPD)."""


class QPStatus(enum.Enum):
    """Verified outcome of a QP solve (see :func:`hocbf.qp.solve_qp`).

    OPTIMAL: the backend reported optimal and the point passed :func:`residual`.
    INFEASIBLE: the backend reported infeasible and :func:`certify_infeasible` agreed.
    NOT_ACTIVE: no QP was solved (a filter decided none was needed).
    FAILED: anything else; ``QPSolution.reason`` says what.
    OVERLAP: used by ``Type2Filter`` when several activation sets contain the state
        (Theorem 3's assumption fails there); the joint QP's own status is in the info.
    """

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    NOT_ACTIVE = "not_active"
    FAILED = "failed"
    OVERLAP = "overlap"


@dataclass(frozen=True, slots=True, eq=False)
class QP:
    """``min 1/2 u'Hu + q'u  s.t.  A u >= c  (general rows),  lower <= u <= upper  (box)``.

    Two ways to build one:

    * ``QP.checked(H, q, A, c, lower, upper)`` validates shapes, finiteness, symmetry,
      positive definiteness and bounds, copies every array to C-contiguous float64,
      and fills defaults (no rows, unbounded box). Use it for anything a user
      typed and in tests. Costs tens of microseconds (a Cholesky factorisation).
    * ``QP(H, q, A, c, lower, upper)`` (the plain dataclass) checks nothing and copies
      nothing (about a microsecond). It is the per-step path of safety filters that
      run at 1 kHz and build their arrays themselves. The caller promises the contract
      below; breaking it gives undefined solver behaviour, not an error.

    Contract (what ``checked`` enforces):
        H: (n, n) float64, symmetric positive definite, n >= 1.
        q: (n,) float64, finite.
        A: (k, n) float64, C-contiguous, finite; k may be 0 (shape (0, n)).
        c: (k,) float64, finite.
        lower: (n,) float64, entries in [-inf, +inf), no NaN.
        upper: (n,) float64, entries in (-inf, +inf], no NaN, ``lower <= upper``.
        row_names: () or k labels of the general rows, used only in messages and logs.

    Arrays are shared, not copied, by the plain constructor: do not mutate them after
    building the QP. The dataclass is frozen but its arrays stay writable, because the
    DAQP wrapper refuses read-only buffers.
    """

    H: np.ndarray
    q: np.ndarray
    A: np.ndarray
    c: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    row_names: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        """Number of decision variables (length of u)."""
        return self.q.shape[0]

    @property
    def k(self) -> int:
        """Number of general rows ``A u >= c``."""
        return self.A.shape[0]

    def row_label(self, i: int) -> str:
        """Name of general row ``i`` for messages: its row name if given, else ``row i``."""
        return f"row {i} ({self.row_names[i]!r})" if self.row_names else f"row {i}"

    @classmethod
    def checked(
        cls,
        H: ArrayLike,
        q: ArrayLike,
        A: ArrayLike | None = None,
        c: ArrayLike | None = None,
        lower: ArrayLike | None = None,
        upper: ArrayLike | None = None,
        row_names: Sequence[str] = (),
    ) -> QP:
        """Validate and copy the data into a QP that satisfies the class contract.

        Args:
            H: (n, n) symmetric positive definite cost matrix.
            q: (n,) linear cost.
            A: (k, n) general rows; None means no rows.
            c: (k,) right-hand sides of ``A u >= c``; None only together with A None.
            lower: (n,) lower box bounds, -inf allowed; None means all -inf.
            upper: (n,) upper box bounds, +inf allowed; None means all +inf.
            row_names: () or k labels for the rows.

        Raises:
            DimensionError: an array has the wrong shape (message: expected vs received).
            QPError: NaN/inf in H, q, A or c; H not symmetric or not positive definite.
            BoundsError: NaN in a bound, lower = +inf, upper = -inf, or lower > upper.
        """
        H_ = _float_array(H, "H")
        if H_.ndim != 2 or H_.shape[0] != H_.shape[1] or H_.shape[0] < 1:
            raise DimensionError(f"H must be a square (n, n) matrix with n >= 1, got {H_.shape}")
        n = H_.shape[0]
        q_ = _float_array(q, "q")
        _expect_shape(q_, (n,), "q", "(n,)")
        if A is None:
            if c is not None:
                raise DimensionError("c was given without A; pass both or neither")
            A_ = np.zeros((0, n))
            c_ = np.zeros(0)
        else:
            if c is None:
                raise DimensionError("A was given without c; pass both or neither")
            A_ = _float_array(A, "A")
            if A_.ndim != 2 or A_.shape[1] != n:
                raise DimensionError(f"A must have shape (k, n) = (k, {n}), got {A_.shape}")
            c_ = _float_array(c, "c")
            _expect_shape(c_, (A_.shape[0],), "c", "(k,)")
        lower_ = np.full(n, -np.inf) if lower is None else _float_array(lower, "lower")
        upper_ = np.full(n, np.inf) if upper is None else _float_array(upper, "upper")
        _expect_shape(lower_, (n,), "lower", "(n,)")
        _expect_shape(upper_, (n,), "upper", "(n,)")
        names = tuple(str(name) for name in row_names)
        if names and len(names) != A_.shape[0]:
            raise DimensionError(
                f"row_names must be empty or have one label per row of A ({A_.shape[0]}), "
                f"got {len(names)}"
            )

        for name, arr in (("H", H_), ("q", q_), ("A", A_), ("c", c_)):
            if not np.all(np.isfinite(arr)):
                bad = np.argwhere(~np.isfinite(arr))[0]
                raise QPError(
                    f"{name} must be finite, got {arr[tuple(bad)]} at index {tuple(bad.tolist())}"
                )
        # Relative tolerance so that H assembled from products (g' M g) still passes.
        if not np.allclose(H_, H_.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(H_).max())):
            gap = np.abs(H_ - H_.T).max()
            raise QPError(f"H must be symmetric, got max |H - H'| = {gap:.3e}")
        try:
            np.linalg.cholesky(H_)
        except np.linalg.LinAlgError:
            eig_min = np.linalg.eigvalsh(H_).min()
            raise QPError(
                f"H must be positive definite, got smallest eigenvalue {eig_min:.3e}"
            ) from None
        _check_bounds(lower_, upper_)

        # Not marked read-only: DAQP's Cython wrapper rejects read-only buffers (it
        # declares them writable though it never writes them), so the copies stay
        # writable and the class contract says "do not mutate".
        H_, q_, A_, c_, lower_, upper_ = (
            np.ascontiguousarray(a) for a in (H_, q_, A_, c_, lower_, upper_)
        )
        return cls(H_, q_, A_, c_, lower_, upper_, names)


def drop_vacuous_rows(qp: QP) -> QP:
    """``qp`` without its switched-off rows ``0 u >= -inf`` (never violated: a combinator
    such as the Type-2 filter keeps a fixed size with them). A row whose c is -inf with a
    non-zero a stays: that is non-finite data, which verification names."""
    keep = ~(np.isneginf(qp.c) & (qp.A == 0).all(axis=1))
    if keep.all():
        return qp
    names = tuple(n for n, k in zip(qp.row_names, keep, strict=True) if k) if qp.row_names else ()
    return QP(qp.H, qp.q, np.ascontiguousarray(qp.A[keep]), qp.c[keep], qp.lower, qp.upper, names)


@dataclass(frozen=True, slots=True, eq=False)
class QPSolution:
    """Verified result of :func:`hocbf.qp.solve_qp`.

    Attributes:
        status: the verified :class:`QPStatus`, never the backend's flag unchecked.
        u: (n,) the point. Set for OPTIMAL, where it satisfies rows and box to within
            PRIMAL_TOL, not exactly (DAQP may leave a bound by up to ~1e-6: clip if the
            actuator needs it). For FAILED it is the backend's rejected point when there
            was one (for diagnosis only, never apply it); None for INFEASIBLE and when no
            point is available.
        residual: :func:`hocbf.qp.residual` of ``u`` (worst scaled violation), nan if
            ``u`` is None.
        solver: name of the backend that ran.
        reason: human-readable explanation of the status.
        iterations: backend iteration count when it reports one.
        least_violation: where a backend's infeasibility claim was checked, the least
            worst scaled violation any input in the box achieves (> PRIMAL_TOL for a
            certified INFEASIBLE); nan otherwise. The fallback reuses it.
    """

    status: QPStatus
    u: np.ndarray | None
    residual: float
    solver: str
    reason: str
    iterations: int | None = None
    least_violation: float = math.nan

    @property
    def ok(self) -> bool:
        """True when ``status`` is OPTIMAL, i.e. ``u`` may be applied."""
        return self.status is QPStatus.OPTIMAL


def _float_array(value: ArrayLike, name: str) -> np.ndarray:
    """Copy ``value`` to a float64 array, naming the argument if it is not numeric."""
    try:
        return np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise DimensionError(f"{name} must be a numeric array, got {value!r}") from err


def _expect_shape(arr: np.ndarray, shape: tuple[int, ...], name: str, symbol: str) -> None:
    if arr.shape != shape:
        raise DimensionError(f"{name} must have shape {symbol} = {shape}, got {arr.shape}")


def _check_bounds(lower: np.ndarray, upper: np.ndarray) -> None:
    """Raise BoundsError unless ``lower <= upper`` elementwise with no NaN."""
    for name, arr in (("lower", lower), ("upper", upper)):
        if np.any(np.isnan(arr)):
            raise BoundsError(f"{name} must not contain NaN, got {arr}")
    if np.any(lower == np.inf) or np.any(upper == -np.inf):
        raise BoundsError(
            f"lower may not be +inf and upper may not be -inf, got lower={lower}, upper={upper}"
        )
    bad = np.flatnonzero(lower > upper)
    if bad.size:
        i = int(bad[0])
        raise BoundsError(
            f"lower <= upper expected for every input, got lower[{i}] = {lower[i]} > "
            f"upper[{i}] = {upper[i]} (lower={lower}, upper={upper})"
        )
