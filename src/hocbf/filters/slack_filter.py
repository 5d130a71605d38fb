"""Baseline: the HOCBF-QP (13) with every barrier row softened by a penalised slack."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.barrier import HOCBF
from hocbf.core.bounds import InputBounds
from hocbf.core.compiled import CompiledFunction, CompileMode
from hocbf.core.symbolic import as_vector
from hocbf.core.system import ControlAffineSystem
from hocbf.filters.augmented_qp import (
    AugmentedFastPath,
    augmented_step_function,
    checked_barriers,
    evaluate_rows,
    positive,
    row_terms,
    row_terms_function,
    solve_augmented,
)
from hocbf.filters.hocbf_filter import check_bounds, checked_nominal
from hocbf.filters.result import FilterResult, OnInfeasible
from hocbf.qp import PRIMAL_TOL, QP
from hocbf.qp.verify import ROW_NORM_FLOOR, row_scales

DEFAULT_PENALTY = 1e8
"""Default slack penalty [u^2 / row^2]; see :class:`SlackHOCBFFilter`."""


class SlackHOCBFFilter:
    """min ||u - u_nom||^2 + penalty * sum_i s_i^2  s.t.  a_i @ u + s_i >= c_i,  s_i >= 0,  u in U.

    The plain QP (13) with each barrier's HOCBF row softened: feasible whenever the box
    is non-empty (take s_i large), so the paper's infeasibility never occurs; the price
    is that condition (9) may be violated. The QP is solved over z = (u, s) with the
    project's QP layer (s has bounds 0 and +inf) and verified like every other QP.

    The penalty. s_i is in the units of row i (those of c_i: for a relative-degree-2
    barrier on a position, [b] / s^2), so ``penalty`` is in [u]^2 / [row]^2. When the box
    is not binding and one row is active, the QP leaves the fraction
    1 / (1 + penalty * ||a_i||^2) of the needed correction r_i = c_i - a_i @ u_nom as
    slack (a quadratic penalty is never exact: the row is relaxed slightly even where
    QP (13) is feasible). The default 1e8 makes that fraction <= 1e-6 for ||a_i|| >= 0.1
    (the arm's rows, with torques in N m, have ||a_i||_2 of order 0.1 to 10): in the
    arm's case 1 the largest such slack is 3e-8 m^2/s^2 (with 1e6 it was 3e-6, enough to
    flag 555 steps as relaxed). When the box binds, u goes to the box and s_i takes what
    the box cannot do.

    A step is *relaxed* when the returned u violates some barrier's condition (9) by more
    than ``relax_tol``, measured like the QP verification: (c_i - a_i @ u) scaled by
    max(||a_i||_inf, 1e-12) (hocbf.qp.verify's measure). Default PRIMAL_TOL = 1e-6.

    With the ``"daqp"`` solver a step runs on the compiled path (one Function writes the
    z-QP into fixed buffers, see :mod:`hocbf.filters.augmented_qp`); any other solver
    builds a :class:`QP` per step. Both give the same statuses, info and fallbacks.

    Args:
        system: the controlled system.
        barriers: one or more :class:`HOCBF` written for ``system``.
        bounds: the input box U (size n_controls).
        penalty: weight of sum s_i^2 (finite, > 0).
        solver: QP backend name. on_infeasible: as for :class:`HOCBFFilter` (only a
            solver failure can reach the fallback: the QP itself is always feasible).
        relax_tol: tolerance (>= 0) of ``info["relaxed"]``.
        compile: how the per-step terms are evaluated with the ``"daqp"`` solver:
            ``"auto"`` (C code when a compiler is found, cached on disk), ``"jit"`` or
            ``"vm"``; see :mod:`hocbf.core.compiled`.

    ``info`` per step: ``b`` (N,), ``slack`` (N,) the s_i of the QP [row units],
    ``relaxed`` (bool), ``hocbf_violation`` (worst scaled violation of the plain rows by
    u, >= 0) and the QP diagnostics of :class:`HOCBFFilter`.
    A filter evaluates into buffers it owns: use one instance per thread.
    """

    def __init__(
        self,
        system: ControlAffineSystem,
        barriers: HOCBF | Sequence[HOCBF],
        bounds: InputBounds,
        penalty: float = DEFAULT_PENALTY,
        solver: str = "daqp",
        on_infeasible: OnInfeasible | str = OnInfeasible.FALLBACK,
        relax_tol: float = PRIMAL_TOL,
        compile: CompileMode | str = "auto",
    ) -> None:
        self.system = system
        self.barriers = checked_barriers(system, barriers, "SlackHOCBFFilter")
        check_bounds(system, bounds)
        self.bounds = bounds
        self.penalty = positive("penalty", penalty)
        if not (np.isfinite(relax_tol) and relax_tol >= 0):
            raise ValueError(f"relax_tol must be a finite number >= 0, got {relax_tol!r}")
        self.relax_tol = float(relax_tol)
        self.solver = solver
        self.on_infeasible = OnInfeasible.parse(on_infeasible)
        q, n_bar = system.n_controls, len(self.barriers)
        self._rows = row_terms_function(self.barriers)
        self._H = np.diag(np.concatenate([np.ones(q), np.full(n_bar, self.penalty)]))
        self._eye = np.eye(n_bar)
        self._zeros, self._infs = np.zeros(n_bar), np.full(n_bar, np.inf)
        self._names = tuple(f"soft_hocbf:{b.name}" for b in self.barriers)
        mode = CompileMode.parse(compile)
        self._fast = self._violation = None
        if solver == "daqp":
            A, c0, alpha, b = row_terms(self.barriers)
            step = augmented_step_function(
                "slack_hocbf_step", system, A, ca.DM.ones(n_bar), c0 - alpha, b
            )
            fast = AugmentedFastPath(
                step,
                q,
                np.full(n_bar, self.penalty),
                self._zeros,
                self._zeros,
                self._infs,
                bounds,
                self._names,
                mode,
            )
            n = q + n_bar
            # reads the rows and c where the step writes them; u is written per step
            self._violation = CompiledFunction(
                _violation_function(q, n_bar),
                "vm",
                inputs=(None, fast.qp.A.reshape(-1), fast.qp.blower[n:]),
            )
            self._fast = fast

    @property
    def compiled(self) -> bool:
        """True when the per-step terms run as C code (False: CasADi's VM or no DAQP path)."""
        return self._fast is not None and self._fast.compiled

    def build_qp(self, t: float, x: Any, u_nom: Any) -> QP:
        """The softened QP over z = (u (q,), s (N,)) at time t [s], state x, nominal u_nom."""
        return self._step(t, x, u_nom)[0]

    def solve(self, t: float, x: Any, u_nom: Any) -> FilterResult:
        """Filter u_nom (q,) at time t [s] and state x (n,)."""
        fast, check = self._fast, self._violation
        if fast is None or check is None:
            return self._solve_general(t, x, u_nom)
        fast.prepare(t, x, u_nom)
        res, s = fast.solve(self.on_infeasible, {"b": fast.b.copy()})
        check.inputs[0][:] = res.u
        check.evaluate()
        violation = float(check.outputs[0][0])
        res.info.update(slack=s, hocbf_violation=violation, relaxed=violation > self.relax_tol)
        return res

    def _solve_general(self, t: float, x: Any, u_nom: Any) -> FilterResult:
        """:meth:`solve` through a :class:`QP` and ``solve_qp`` (any solver)."""
        qp, info, A, c = self._step(t, x, u_nom)
        res, s = solve_augmented(qp, self.system.n_controls, self.solver, self.on_infeasible, info)
        violation = max(0.0, float(((c - A @ res.u) / row_scales(A)).max()))
        res.info.update(slack=s, hocbf_violation=violation, relaxed=violation > self.relax_tol)
        return res

    def _step(
        self, t: float, x: Any, u_nom: Any
    ) -> tuple[QP, dict[str, Any], np.ndarray, np.ndarray]:
        """The z-QP, the info so far, and the plain rows (A (N, q), c (N,))."""
        x = as_vector(x, self.system.n_states, "x")
        u_nom = checked_nominal(u_nom, self.system.n_controls)
        A, c0, alpha, b = evaluate_rows(self._rows, x)
        c = c0 - alpha
        lo, hi = self.bounds.at(t)
        qp = QP(
            self._H,
            np.concatenate([-u_nom, self._zeros]),
            np.hstack([A, self._eye]),
            c,
            np.concatenate([lo, self._zeros]),
            np.concatenate([hi, self._infs]),
            self._names,
        )
        return qp, {"b": b}, A, c

    def __repr__(self) -> str:
        names = [b.name for b in self.barriers]
        return (
            f"SlackHOCBFFilter(barriers={names}, penalty={self.penalty:g}, "
            f"relax_tol={self.relax_tol:g}, solver={self.solver!r})"
        )


def _violation_function(q: int, n_bar: int) -> ca.Function:
    """(u (q), A_z (N (q + N), row-major), c (N)) -> [worst scaled violation of the plain
    rows a_i @ u >= c_i, >= 0]: the ``hocbf_violation`` of the general path, where
    a_i is the first q entries of row i of A_z and the scale is qp.verify's
    max(||a_i||_inf, ROW_NORM_FLOOR)."""
    u = ca.SX.sym("u", q)
    a_flat = ca.SX.sym("A_z", n_bar * (q + n_bar))
    c = ca.SX.sym("c", n_bar)
    worst = ca.SX(0.0)
    for i in range(n_bar):
        row = a_flat[i * (q + n_bar) : i * (q + n_bar) + q]
        scale = ca.fmax(ROW_NORM_FLOOR, ca.mmax(ca.fabs(row)))
        worst = ca.fmax(worst, (c[i] - ca.dot(row, u)) / scale)
    return ca.Function("slack_hocbf_violation", [u, a_flat, c], [worst])
