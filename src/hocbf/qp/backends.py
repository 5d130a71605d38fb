"""Solver adapters: the only code in hocbf that knows a QP solver's format.

Each adapter takes a :class:`~hocbf.qp.problem.QP` (``A u >= c``, box bounds) and
returns a :class:`RawResult` with the backend's claim normalised to a :class:`RawFlag`.
Nothing here is trusted: :func:`hocbf.qp.solve_qp` verifies every claim.

Backends and their formats:

* ``daqp`` (default, required dependency): ``blower <= [u; A u] <= bupper``, the
  first n entries being simple bounds. Each row is handed divided by its scale
  :func:`~hocbf.qp.problem.row_scales` (unit inf-norm), so DAQP's primal tolerance
  applies to the measure :mod:`hocbf.qp.verify` checks, and widely scaled feasible QPs
  are no longer called infeasible. Takes +-inf directly (tested against quadprog
  on random problems with infinite bounds: same points and flags as with +-1e30).
* ``quadprog`` (GPL, optional): ``min 1/2 u'Gu - a'u  s.t.  C' u >= b``; signals
  infeasibility only through a ValueError message. Its loop has no iteration limit and
  never ends on some data, so it is called only when :func:`quadprog_precondition`
  passes, on scaled data.
* ``osqp`` (optional): ``l <= [A; I] u <= u_``, ADMM, so first-order accuracy; run
  with eps_abs = eps_rel = 1e-9 and polishing.
* ``clarabel`` (optional): ``A u + s = b, s >= 0`` (interior point).

Optional backends are imported on first use, so ``import hocbf.qp`` never imports them.
"""

from __future__ import annotations

import enum
import importlib
import math
import sys
from collections.abc import Callable
from types import ModuleType
from typing import NamedTuple

import numpy as np

from hocbf.errors import HocbfError, SolverNotInstalledError
from hocbf.qp.problem import QP, ROW_NORM_FLOOR, row_scales


class UnknownSolverError(HocbfError, ValueError):
    """A solver name that is not one of :data:`SOLVERS`."""


class RawFlag(str, enum.Enum):
    """A backend's own claim, before verification (a str so it logs as plain text)."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    ERROR = "error"


class RawResult(NamedTuple):
    """Unverified backend output.

    Attributes:
        u: (n,) point when ``flag`` is OPTIMAL, else None (backends return garbage
            iterates on failure; passing them on would invite their use).
        flag: the backend's claim.
        iterations: iteration count if the backend reports one.
        message: the backend's own status text, for ``QPSolution.reason``.
        lam: DAQP's multipliers (n + k,) of an OPTIMAL answer (box first; > 0 at an upper
            side, < 0 at a lower one, 0 off its working set), else None.
    """

    u: np.ndarray | None
    flag: RawFlag
    iterations: int | None
    message: str
    lam: np.ndarray | None = None


# name -> (module to import, pip extra). daqp is a requirement, so its hint has no extra.
_MODULES: dict[str, tuple[str, str]] = {
    "daqp": ("daqp", "pip install daqp"),
    "quadprog": ("quadprog", "pip install 'hocbf[quadprog]'"),
    "osqp": ("osqp", "pip install 'hocbf[osqp]'"),
    "clarabel": ("clarabel", "pip install 'hocbf[clarabel]'"),
}
SOLVERS: tuple[str, ...] = tuple(_MODULES)
"""Every backend name :func:`hocbf.qp.solve_qp` accepts, installed or not."""


def load_backend(solver: str) -> ModuleType:
    """Import a backend's module, or raise SolverNotInstalledError with the pip hint."""
    module_name, hint = _MODULES[solver]
    # sys.modules lookup first: the daqp path runs at 1 kHz and import_module costs ~1 us.
    # A None entry (an import that failed before, or a test blocking it) falls through.
    module = sys.modules.get(module_name)
    if module is not None:
        return module
    try:
        return importlib.import_module(module_name)
    except ImportError as err:
        raise SolverNotInstalledError(
            f"solver {solver!r} needs the optional package {module_name}: {hint} ({err})"
        ) from err


def available_solvers() -> list[str]:
    """Names in :data:`SOLVERS` whose package imports (this imports them)."""
    names = []
    for name in SOLVERS:
        try:
            load_backend(name)
        except SolverNotInstalledError:
            continue
        names.append(name)
    return names


# --- daqp -----------------------------------------------------------------------------

# DAQP reads sense as a C int array and copies it into its own workspace (setup_daqp
# mallocs work->sense), so one zero array per size can be shared across calls.
_DAQP_SENSE: dict[int, np.ndarray] = {}
_INF_ROWS: dict[int, np.ndarray] = {}
DAQP_INFEASIBLE = -1
"""DAQP's exit flag for an infeasible QP."""
_DAQP_INFEASIBLE = DAQP_INFEASIBLE
# Exit flags from DAQP's constants.h; 2 (soft optimal) needs soft rows, which we never use.
_DAQP_EXITFLAGS = {
    2: "soft optimal",
    1: "optimal",
    -1: "infeasible",
    -2: "cycling detected",
    -3: "unbounded",
    -4: "iteration limit reached",
    -5: "nonconvex (H could not be factored)",
    -6: "overdetermined initial active set",
    -7: "time limit reached",
}
# Formatted once: building the string per call would cost ~0.5 us on the 1 kHz path.
_DAQP_MESSAGES = {flag: f"daqp exitflag {flag}: {text}" for flag, text in _DAQP_EXITFLAGS.items()}


def solve_daqp(qp: QP, primal_tol: float | None = None) -> RawResult:
    """DAQP adapter (hot path: one call per control step).

    Args:
        qp: the problem.
        primal_tol: DAQP's primal feasibility tolerance; None keeps its default (1e-6,
            equal to PRIMAL_TOL). Tighter values are used where a point must sit inside
            the box to round-off (:func:`hocbf.qp.closest_least_violation`).
    """
    daqp = load_backend("daqp")
    n, k = qp.A.shape[1], qp.A.shape[0]
    sense = _DAQP_SENSE.get(n + k)
    if sense is None:
        sense = _DAQP_SENSE.setdefault(n + k, np.zeros(n + k, dtype=np.intc))
    inf_rows = _INF_ROWS.get(k)
    if inf_rows is None:
        inf_rows = _INF_ROWS.setdefault(k, np.full(k, np.inf))
    A, c = qp.A, qp.c
    if k:
        # unit rows: DAQP misjudges feasibility when row norms span many decades
        # divided as PreparedQP's compiled prepare step does: both hand DAQP the same bits
        scale = row_scales(A)
        A, c = A / scale[:, None], c / scale
    # A u >= c is c <= A u <= +inf; the first n entries are the box.
    bupper = np.concatenate((qp.upper, inf_rows))
    blower = np.concatenate((qp.lower, c))
    if primal_tol is None:
        x, _, exitflag, info = daqp.solve(qp.H, qp.q, A, bupper, blower, sense)
    else:
        x, _, exitflag, info = daqp.solve(
            qp.H, qp.q, A, bupper, blower, sense, primal_tol=primal_tol
        )
    raw = daqp_result(x, exitflag, info["iterations"])
    return raw._replace(lam=info.get("lam")) if raw.flag is RawFlag.OPTIMAL else raw


DAQP_RETRIES = (
    {"columns": False, "normalise": False, "sing_tol": 1e-15},
    {"columns": True, "normalise": True, "sing_tol": 1e-15},
    {"columns": True, "normalise": False, "sing_tol": 1e-15},
)
"""The variants of :func:`solve_daqp_columns` that :func:`hocbf.qp.solve.verify` tries,
in order, when DAQP's row-scaled answer does not verify."""


def solve_daqp_columns(
    qp: QP, columns: bool = True, normalise: bool = True, sing_tol: float | None = None
) -> RawResult:
    """DAQP on ``qp`` with the columns equilibrated as well as the rows (not the hot path).

    u = D v with ``D_j`` the power of two nearest ``1 / max_i |a_ij / s_i|`` (exact;
    ``columns=False``: D = I, the rows scaled only);
    ``normalise``: the objective divided by the largest entry of ``D H D`` (same
    minimiser); ``sing_tol``: DAQP's singularity threshold (default 3.7e-11). Why: a
    slack whose coefficient is 1e-2..1e-10 of its row's norm, with penalty 1e8, gives
    DAQP's factor a pivot ``a^2 / H`` below its absolute singularity threshold, and it
    calls the (feasible) QP infeasible; the scaled objective lifts that pivot, the lower
    threshold accepts it. Returns u itself (D v clipped into the box).
    """
    A, c = qp.A, qp.c
    d = np.ones(qp.n)
    if qp.k:
        scale = row_scales(A)
        A, c = A / scale[:, None], c / scale
        if columns:
            big = np.abs(A).max(axis=0)
            d = np.exp2(np.round(np.log2(1.0 / np.where(big > 0, big, 1.0))))
    H, q = d[:, None] * qp.H * d[None, :], qp.q * d
    if normalise:
        size = float(np.abs(H).max())
        if size > 0 and math.isfinite(size):
            H, q = H / size, q / size
    daqp = load_backend("daqp")
    k, n = qp.k, qp.n
    bupper = np.concatenate((qp.upper / d, np.full(k, np.inf)))
    blower = np.concatenate((qp.lower / d, c))
    sense = np.zeros(n + k, dtype=np.intc)
    options = {} if sing_tol is None else {"sing_tol": sing_tol}
    x, _, exitflag, info = daqp.solve(H, q, np.ascontiguousarray(A * d[None, :]), bupper,
                                      blower, sense, **options)  # fmt: skip
    # D v leaves the box by DAQP's tolerance times D_j (large for a slack column): the
    # point is clipped, and the caller measures the clipped point, which is what it returns
    u = None if x is None else np.clip(x * d, qp.lower, qp.upper)
    raw = daqp_result(u, exitflag, info["iterations"])
    return RawResult(raw.u, raw.flag, raw.iterations, f"{raw.message} (columns scaled)")


def daqp_result(x: np.ndarray | None, exitflag: int, iterations: int | None) -> RawResult:
    """DAQP's output (point, exit flag, iteration count) as a :class:`RawResult`."""
    message = _DAQP_MESSAGES.get(exitflag) or f"daqp exitflag {exitflag}: unknown"
    if exitflag > 0:
        return RawResult(x, RawFlag.OPTIMAL, iterations, message)
    flag = RawFlag.INFEASIBLE if exitflag == _DAQP_INFEASIBLE else RawFlag.ERROR
    return RawResult(None, flag, iterations, message)


# --- quadprog -------------------------------------------------------------------------

# quadprog's only infeasibility signal; compared for equality, not by substring.
_QUADPROG_INFEASIBLE = "constraints are inconsistent, no solution"
QUADPROG_MAX_COND = 1e15
"""quadprog is not called when cond(H) exceeds this: its answers would be round-off."""
QUADPROG_MAX_MAGNITUDE = 1e100
"""quadprog is not called when, after the scaling below, an entry of q, c or a finite
bound exceeds this in magnitude: its Goldfarb-Idnani loop squares such numbers, gets
inf/NaN step lengths and then never terminates (found by `tests/qp/fuzz_qp.py`: H = 1e-300,
q = 0.19 loops forever; there is no iteration limit and Ctrl-C cannot stop it)."""


def quadprog_precondition(qp: QP) -> str | None:
    """Why quadprog must not be called on ``qp`` (it might not return); None if it may.

    Checked on the problem as the adapter hands it over (H and q divided by max |H|,
    rows divided by their scales): finite data, cond(H) <= QUADPROG_MAX_COND, and
    every entry of q, c and the finite bounds within QUADPROG_MAX_MAGNITUDE.
    """
    H, q, A, c = _quadprog_scaled(qp)
    data = (H, q, A, c, qp.lower[np.isfinite(qp.lower)], qp.upper[np.isfinite(qp.upper)])
    if (
        not all(np.isfinite(a).all() for a in data[:4])
        or np.isnan(qp.lower).any()
        or np.isnan(qp.upper).any()
    ):
        return "data not finite"
    eig = np.linalg.eigvalsh(H)
    if eig[0] <= 0 or eig[-1] > QUADPROG_MAX_COND * eig[0]:
        with np.errstate(over="ignore"):
            cond = math.inf if eig[0] <= 0 else eig[-1] / eig[0]
        return f"cond(H) = {cond:.3e} > {QUADPROG_MAX_COND:g} (or H not positive definite)"
    for name, arr in zip(("q", "c", "lower", "upper"), data[1:2] + data[3:], strict=True):
        if arr.size and np.abs(arr).max() > QUADPROG_MAX_MAGNITUDE:
            return (
                f"|{name}| = {np.abs(arr).max():.3e} > {QUADPROG_MAX_MAGNITUDE:g} after scaling "
                f"H to unit size (quadprog may loop forever on such data)"
            )
    return None


def _quadprog_scaled(qp: QP) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """H, q divided by max |H| (same minimiser), rows and c divided by their scales."""
    with np.errstate(all="ignore"):
        size = float(np.abs(qp.H).max())
        size = size if size > 0 and math.isfinite(size) else 1.0
        scale = row_scales(qp.A)
        return qp.H / size, qp.q / size, qp.A / scale[:, None], qp.c / scale


def solve_quadprog(qp: QP) -> RawResult:
    """quadprog adapter: ``min 1/2 u'Gu - a'u  s.t.  C' u >= b`` (Goldfarb-Idnani).

    Guarded so that it always returns: :func:`quadprog_precondition` must pass (else
    an ERROR result naming the reason), the objective is divided by max |H| and the rows
    by their scales, and zero rows are not passed (``0 >= c_i`` is decided here: with
    ``c_i > PRIMAL_TOL`` the claim is INFEASIBLE, which :func:`hocbf.qp.solve_qp` certifies).
    """
    quadprog = load_backend("quadprog")
    reason = quadprog_precondition(qp)
    if reason is not None:
        return RawResult(None, RawFlag.ERROR, None, f"quadprog not called: {reason}")
    from hocbf.qp.verify import PRIMAL_TOL  # verify imports this module

    H, q, A, c = _quadprog_scaled(qp)
    zero = np.abs(qp.A).max(axis=1) < ROW_NORM_FLOOR if qp.k else np.zeros(0, dtype=bool)
    # a zero row keeps its units (scale 1): it holds within the tolerance or nowhere
    if np.any(c[zero] > PRIMAL_TOL):
        return RawResult(None, RawFlag.INFEASIBLE, None,
                         "quadprog: a zero row needs 0 >= c > PRIMAL_TOL")  # fmt: skip
    A, c = A[~zero], c[~zero]
    eye = np.eye(qp.n)
    # An input with lower == upper is one equality (quadprog's first meq columns): as two
    # opposite inequalities it made quadprog call feasible QPs inconsistent.
    fixed = qp.lower == qp.upper
    has_lower = np.isfinite(qp.lower) & ~fixed
    has_upper = np.isfinite(qp.upper) & ~fixed
    # Infinite box sides are dropped: quadprog has no notion of an absent bound.
    C = np.vstack((eye[fixed], A, eye[has_lower], -eye[has_upper])).T
    b = np.concatenate((qp.lower[fixed], c, qp.lower[has_lower], -qp.upper[has_upper]))
    try:
        if b.size:
            x, _, _, iters, _, _ = quadprog.solve_qp(H, -q, C, b, int(fixed.sum()))
        else:
            # quadprog indexes C[0] even when C has zero columns, so call it without C.
            x, _, _, iters, _, _ = quadprog.solve_qp(H, -q)
    except ValueError as err:
        flag = RawFlag.INFEASIBLE if str(err) == _QUADPROG_INFEASIBLE else RawFlag.ERROR
        return RawResult(None, flag, None, f"quadprog: {err}")
    return RawResult(x, RawFlag.OPTIMAL, int(iters[0]), "quadprog: solved")


# --- osqp -----------------------------------------------------------------------------

# ADMM stops at eps_abs + eps_rel * scale; the defaults (1e-3) give points that fail the
# residual check, 1e-9 with polishing gives active-set accuracy on small problems.
_OSQP_SETTINGS = {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 100_000}
_OSQP_INFEASIBLE = ("primal infeasible", "primal infeasible inaccurate")


def solve_osqp(qp: QP) -> RawResult:
    """OSQP adapter: ``l <= [A; I] u <= u`` in sparse upper-triangular format."""
    osqp = load_backend("osqp")
    from scipy import sparse  # scipy is a requirement; deferred with the backend

    P = sparse.triu(qp.H, format="csc")
    M = sparse.vstack((sparse.csc_matrix(qp.A), sparse.identity(qp.n)), format="csc")
    lo = np.concatenate((qp.c, qp.lower))
    hi = np.concatenate((np.full(qp.k, np.inf), qp.upper))
    # osqp 1.0 renamed "polish" to "polishing" (the old name warns).
    major = int(str(getattr(osqp, "__version__", "1")).split(".")[0])
    polish = {"polishing": True} if major >= 1 else {"polish": True}
    solver = osqp.OSQP()
    solver.setup(P, qp.q, M, lo, hi, **_OSQP_SETTINGS, **polish)
    try:
        result = solver.solve(raise_error=False)
    except TypeError:  # osqp < 1.0 has no raise_error and never raises
        result = solver.solve()
    status = result.info.status
    message = f"osqp: {status}"
    # Status strings are identical in osqp 0.6 and 1.x, unlike the integer codes.
    if status == "solved":
        return RawResult(np.array(result.x), RawFlag.OPTIMAL, result.info.iter, message)
    flag = RawFlag.INFEASIBLE if status in _OSQP_INFEASIBLE else RawFlag.ERROR
    return RawResult(None, flag, result.info.iter, message)


# --- clarabel -------------------------------------------------------------------------


def solve_clarabel(qp: QP) -> RawResult:
    """Clarabel adapter: ``G u + s = h, s >= 0`` with ``G = [-A; I; -I]``."""
    clarabel = load_backend("clarabel")
    from scipy import sparse

    eye = np.eye(qp.n)
    has_lower = np.isfinite(qp.lower)
    has_upper = np.isfinite(qp.upper)
    # A u >= c  <=>  -A u + s = -c;  u <= upper  <=>  u + s = upper;  u >= lower likewise.
    G = np.vstack((-qp.A, eye[has_upper], -eye[has_lower]))
    h = np.concatenate((-qp.c, qp.upper[has_upper], -qp.lower[has_lower]))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    cones = [clarabel.NonnegativeConeT(h.size)] if h.size else []
    solver = clarabel.DefaultSolver(
        sparse.triu(qp.H, format="csc"), qp.q, sparse.csc_matrix(G), h, cones, settings
    )
    solution = solver.solve()
    status = solution.status
    message = f"clarabel: {status}"
    if status == clarabel.SolverStatus.Solved:
        return RawResult(np.array(solution.x), RawFlag.OPTIMAL, solution.iterations, message)
    infeasible = status == clarabel.SolverStatus.PrimalInfeasible
    flag = RawFlag.INFEASIBLE if infeasible else RawFlag.ERROR
    return RawResult(None, flag, solution.iterations, message)


_ADAPTERS: dict[str, Callable[[QP], RawResult]] = {
    "daqp": solve_daqp,
    "quadprog": solve_quadprog,
    "osqp": solve_osqp,
    "clarabel": solve_clarabel,
}


def solve_raw(qp: QP, solver: str = "daqp") -> RawResult:
    """Run one backend on ``qp`` and return its unverified claim.

    Raises:
        UnknownSolverError: ``solver`` is not in :data:`SOLVERS` (message lists them).
        SolverNotInstalledError: the backend's package is missing (message: pip hint).
    """
    adapter = _ADAPTERS.get(solver)
    if adapter is None:
        raise UnknownSolverError(
            f"unknown solver {solver!r}; valid names are {', '.join(SOLVERS)} "
            f"(installed: {', '.join(available_solvers())})"
        )
    return adapter(qp)
