"""The numeric driver of a filter's step Function: one control step on fixed buffers.

The step Function (C code or CasADi's VM) writes the QP straight into a
:class:`~hocbf.qp.fast.PreparedQP`; DAQP solves it and the verdict of
:mod:`hocbf.qp.measure` (the rollout's: data check, residual, KKT) decides whether its
answer is trusted. Every other outcome goes through :func:`hocbf.qp.solve.verify`
(certificates) and :func:`interpret` (policy and fallback), exactly as ``solve_qp``.
Other solvers get a :class:`~hocbf.qp.QP` copy of the same data.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hocbf.core.compiled import CompiledFunction, CompileMode
from hocbf.core.symbolic import as_vector
from hocbf.errors import InfeasibleQPError, NonFiniteInputError
from hocbf.filters.fused_step import (
    FAILED_CALL,
    NON_FINITE,
    NOT_ACTIVE,
    OVERLAP,
    TRUSTED,
    FusedStep,
    glue,
)
from hocbf.filters.result import FilterResult, OnInfeasible
from hocbf.filters.step import FilterStep
from hocbf.qp import QP, QPSolution, QPStatus, closest_least_violation, solve_qp
from hocbf.qp.fast import PreparedQP
from hocbf.qp.problem import drop_vacuous_rows
from hocbf.qp.solve import OPTIMAL_REASON
from hocbf.qp.verify import VerificationError

NOT_ACTIVE_REASON = "no QP at this step: no activation set holds the state (u = clip(u_nom))"
_NOT_ACTIVE = {"qp_status": QPStatus.NOT_ACTIVE, "solver_reason": NOT_ACTIVE_REASON,
               "residual": math.nan, "fallback": False, "worst_violation": 0.0}  # fmt: skip


class StepDriver:
    """Buffers, compiled step and prepared QP of one filter (not re-entrant).

    Args:
        step: the filter's :class:`FilterStep`.
        bounds: its :class:`~hocbf.core.bounds.InputBounds` (read per step if time-varying).
        settings: the filter's live settings array, used as the step's ``s`` buffer.
        solver: QP backend; ``"daqp"`` runs on the prepared buffers.
        mode: how the step Function is evaluated.
    """

    def __init__(
        self, step: FilterStep, bounds: Any, settings: np.ndarray, solver: str, mode: CompileMode
    ) -> None:
        self.step, self.bounds, self.solver = step, bounds, solver
        qp = self.qp = PreparedQP(step.nz, step.k, step.row_names, scaled_rows=True,
                                   compile=mode, hessian=step.hessian)  # fmt: skip
        outputs = (qp.H.reshape(-1), qp.f, qp.A.reshape(-1), qp.blower, qp.bupper)
        # the C compiler gets the MX form (block copies of the parts' outputs), the VM
        # the SX step (no MX node overhead); the values are the same
        native = step.function if mode is CompileMode.VM else step.c_function
        # with DAQP on the direct call, the step's library also holds the one C call of
        # step, DAQP and verdict (filters/fused_step.py)
        fuse = solver == "daqp" and qp._direct is not None and FUSED
        verdict = qp._check.function
        self.fn = CompiledFunction(native, mode, inputs=(None,) * 8 + (settings,),
                                   outputs=outputs, driver=glue(verdict) if fuse else "",
                                   extra=(verdict,) if fuse else ())  # fmt: skip
        (self.t, self.x, self.u_nom, self.lower, self.upper, *self.rates, self.p, _) = (
            self.fn.inputs
        )
        self.mode, self.u_pass, self.flags, self.diag = self.fn.outputs[5:]
        self.post = None
        if step.post_diagnostics.size:
            self.post = CompiledFunction(step.post_function, "vm", inputs=(*self.fn.inputs, None))
        self.varying = bounds.is_time_varying
        if not self.varying:
            self._write_bounds(0.0)
        # read at every step: looked up once here
        self._daqp = solver == "daqp"
        self._x_shape, self._u_shape = self.x.shape, self.u_nom.shape
        self._x_mv, self._u_mv, self._t_mv = map(memoryview, (self.x, self.u_nom, self.t))
        self._evaluate, self._u_is_z = self.fn.evaluate, step.nz == step.q
        self._fused_step, self._fused = None, None
        if fuse and self.fn.compiled:
            self._fused_step = FusedStep(self.fn, qp)  # holds the tables the call reads
            self._fused = self._fused_step.call
            qp._raw = None  # solution() reads the direct call's flag and iterations
            self._verdict, self._clipped = qp._check.outputs
        # u is z and no post diagnostics: a trusted step returns the clipped point itself
        self._plain = self.post is None and self._u_is_z

    @property
    def compiled(self) -> bool:
        return self.fn.compiled

    def _write_bounds(self, t: float) -> None:
        self.lower[:], self.upper[:] = self.bounds.at(t)
        self.rates[0][:], self.rates[1][:] = self.bounds.rate(t)

    def evaluate(self, t: float, x: Any, u_nom: Any, p: np.ndarray | None) -> list[float]:
        """Write the step's inputs and evaluate it (the QP is then in ``self.qp``).

        Returns the step's flags [overlap, finite]. Raises NonFiniteInputError for a NaN
        or infinite x or u_nom (the step's finite flag covers them, so the check costs
        nothing on a finite step).
        """
        self._write(t, x, u_nom, p)
        self._evaluate()
        flags = self.flags.tolist()
        if flags[1] < 0.5:
            self.check_inputs()
        return flags

    def _write(self, t: float, x: Any, u_nom: Any, p: np.ndarray | None) -> None:
        """Write the step's inputs into its buffers."""
        # the fast path only for float64 arrays: a complex one would lose its imaginary part
        # (through memoryviews: half the cost of a NumPy slice assignment, the same copy)
        if x.__class__ is np.ndarray and x.dtype is _F64 and x.shape == self._x_shape:
            self._x_mv[:] = x
        else:
            self.x[:] = as_vector(x, self._x_shape[0], "x")
        if u_nom.__class__ is np.ndarray and u_nom.dtype is _F64 and u_nom.shape == self._u_shape:
            self._u_mv[:] = u_nom
        else:
            self.u_nom[:] = as_vector(u_nom, self._u_shape[0], "u_nom")
        self._t_mv[0] = t
        if self.varying:
            self._write_bounds(t)
        if p is not None and p is not self.p:  # SafetyFilter.solve writes self.p itself
            self.p[:] = p

    def check_inputs(self) -> None:
        """NonFiniteInputError if x or u_nom holds NaN or inf (after a non-finite step)."""
        for buffer, what in ((self.x, "x"), (self.u_nom, "u_nom")):
            if not np.isfinite(buffer).all():
                raise NonFiniteInputError(f"{what} must be finite, got {buffer.tolist()}")

    def solve(self, t: float, x: Any, u_nom: Any, p: np.ndarray | None,
              policy: OnInfeasible) -> FilterResult:  # fmt: skip
        """One control step: u (q,), the verified status and the filter's info.

        ``info`` is decoded when first read (:meth:`FilterResult.deferred`) from copies of
        this step's diagnostics, so the buffers are free for the next step.
        """
        outcome, overlap = FAILED_CALL, False
        if self._fused is not None:  # the same tests in C, on the same buffers
            self._write(t, x, u_nom, p)
            code = self._fused()
            if code == TRUSTED and self._plain:  # the common step: a verified optimum
                diag, z = self.diag.copy(), self._clipped.copy()
                self.qp.residual = residual = self._verdict.item(0)
                return FilterResult.deferred(z, _OPTIMAL, self._info, (diag, residual, None))
            if code >= 0:
                outcome, overlap = code & ~OVERLAP, bool(code & OVERLAP)
            if outcome == NON_FINITE:
                self.check_inputs()
        if outcome == FAILED_CALL:
            flags = self.evaluate(t, x, u_nom, p)
            overlap = flags[0] > 0.5
            outcome = (NON_FINITE if flags[1] < 0.5 else
                       NOT_ACTIVE if self.mode.item() < 0.5 else _SOLVE)  # fmt: skip
        diag = self.diag.copy()
        if outcome == NON_FINITE:
            z, status, common = self._non_finite()
        elif outcome == NOT_ACTIVE:
            z = np.zeros(self.step.nz)
            z[: self.step.q] = self.u_pass
            status, common = QPStatus.NOT_ACTIVE, _NOT_ACTIVE
        elif outcome == TRUSTED:  # DAQP's point passed the verdict: clipped to the box
            self.qp.residual = self._verdict.item(0)
            z, status, common = self._clipped.copy(), QPStatus.OPTIMAL, self.qp.residual
        elif outcome == _SOLVE and self._daqp and (z := self.qp.solve_point()) is not None:
            status, common = QPStatus.OPTIMAL, self.qp.residual  # the verified optimum
        else:  # UNTRUSTED (the fused call's DAQP answer) or no verified optimum
            z, status, common = self._unsolved(policy)
        if overlap:  # Type-2 overlap: the QP's own status stays in qp_status
            status = QPStatus.OVERLAP
        post = None
        if self.post is not None:
            self.post.inputs[-1][:] = z
            self.post.evaluate()
            post = self.post.outputs[0].copy()
        u = z if self._u_is_z else z[: self._u_shape[0]].copy()
        return FilterResult.deferred(u, status, self._info, (diag, common, post))

    def _info(self, diag: np.ndarray, common: Any, post: np.ndarray | None) -> dict[str, Any]:
        """The step's info: its diagnostics, the QP outcome (``common``: the entries, or
        the residual of a verified optimum) and the post diagnostics."""
        info = self.step.diagnostics.decode(diag)
        if isinstance(common, float):
            info.update(qp_status=QPStatus.OPTIMAL, solver_reason=OPTIMAL_REASON,
                        residual=common, fallback=False, worst_violation=0.0)  # fmt: skip
        else:
            info.update(common)
        if post is not None:
            info.update(self.step.post_diagnostics.decode(post))
        return info

    def _unsolved(self, policy: OnInfeasible) -> tuple[np.ndarray, QPStatus, dict[str, Any]]:
        """A QP DAQP did not solve to a verified optimum, or another solver's answer."""
        # switched-off Type-2 rows are not part of what a fallback or an error reports
        snapshot = drop_vacuous_rows(self.qp.snapshot())
        # DAQP's own answer is verified (no second solve); other solvers solve the copy
        if self.solver == "daqp":
            solution = self.qp.solution(snapshot)
        else:
            solution = solve_qp(snapshot, self.solver)
        common: dict[str, Any] = {}
        z, status = interpret(snapshot, solution, policy, common)
        return z, status, common

    def _non_finite(self) -> tuple[np.ndarray, QPStatus, dict[str, Any]]:
        """FAILED naming the non-finite rows; the fallback drops them (documented)."""
        qp = drop_vacuous_rows(self.qp.snapshot())
        bad = ~(np.isfinite(qp.A).all(axis=1) & np.isfinite(qp.c))
        names = [qp.row_label(i) for i in np.flatnonzero(bad)]
        what = ", ".join(names) if names else "the cost or a switching quantity (activation)"
        reason = f"non-finite data in {what}: the step's terms are NaN or inf at this state"
        keep = ~bad
        finite = QP(qp.H, np.nan_to_num(qp.q), qp.A[keep], qp.c[keep], qp.lower, qp.upper,
                    tuple(n for n, k in zip(qp.row_names, keep, strict=True) if k))  # fmt: skip
        try:
            z, worst = closest_least_violation(finite)
        except VerificationError as err:
            z, worst = unconstrained_in_box(finite), math.nan
            reason += f"; no least-violation input could be computed ({err})"
        common = dict(qp_status=QPStatus.FAILED, solver_reason=reason, residual=math.nan,
                      fallback=True, worst_violation=float(worst))  # fmt: skip
        return z, QPStatus.FAILED, common


def interpret(
    qp: QP, solution: QPSolution, policy: OnInfeasible, info: dict[str, Any]
) -> tuple[np.ndarray, QPStatus]:
    """The point to apply and the status of a verified QP answer, under the policy.

    Fills info's common entries (qp_status, solver_reason, residual, fallback,
    worst_violation); raises :class:`InfeasibleQPError` for a certified infeasible QP
    under ``OnInfeasible.RAISE``; otherwise an unsolved QP gets the least-violation input.
    """
    info.update(qp_status=solution.status, solver_reason=solution.reason)
    if solution.status is QPStatus.OPTIMAL and solution.u is not None:
        # The residual is verified <= PRIMAL_TOL; clipping removes only that round-off.
        z = np.clip(solution.u, qp.lower, qp.upper)
        info.update(residual=solution.residual, fallback=False, worst_violation=0.0)
        return z, QPStatus.OPTIMAL
    if policy is OnInfeasible.RAISE and solution.status is QPStatus.INFEASIBLE:
        raise InfeasibleQPError(
            f"safety-filter QP is infeasible (certified): {solution.reason}", qp, solution
        )
    # a certified infeasible QP's least violation is known: the fallback starts from it
    least = solution.least_violation if solution.status is QPStatus.INFEASIBLE else None
    try:
        z, worst = closest_least_violation(qp, least)
    except VerificationError as err:
        z, worst = unconstrained_in_box(qp), math.nan
        info.update(qp_status=QPStatus.FAILED, solver_reason=(
            f"{solution.reason}; no least-violation input could be computed ({err}): u is "
            "the box point nearest the unconstrained minimiser"))  # fmt: skip
        info.update(residual=math.nan, fallback=True, worst_violation=worst)
        return z, QPStatus.FAILED
    info.update(residual=math.nan, fallback=True, worst_violation=float(worst))
    return z, solution.status


_F64 = np.dtype(np.float64)
_OPTIMAL = QPStatus.OPTIMAL
_SOLVE = -2  # the Python path's outcome: DAQP and the verdict still to run
# False: the step, DAQP and the verdict called one by one from Python (tests compare the two)
FUSED = True


def unconstrained_in_box(qp: QP) -> np.ndarray:
    """The unconstrained minimiser ``-H^-1 q`` clipped into the box (for a filter's
    diagonal weight: the box point nearest u_nom); the box point nearest 0 if H is
    singular. The last resort where no least-violation input exists."""
    try:
        z = np.linalg.solve(qp.H, -qp.q)
    except np.linalg.LinAlgError:
        z = np.zeros(qp.n)
    z = np.where(np.isfinite(z), z, 0.0)
    return np.clip(z, qp.lower, qp.upper)
