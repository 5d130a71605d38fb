"""The plain HOCBF safety filter, paper QP (13), for one or several barriers."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hocbf.core.barrier import HOCBF
from hocbf.core.bounds import InputBounds
from hocbf.core.symbolic import as_vector
from hocbf.core.system import ControlAffineSystem
from hocbf.errors import DimensionError, InfeasibleQPError
from hocbf.filters.result import FilterResult, OnInfeasible
from hocbf.qp import QP, QPSolution, QPStatus, closest_least_violation, solve_qp


class HOCBFFilter:
    """min ||u - u_nom||^2  s.t.  every barrier's HOCBF row  a_i @ u >= c_i,  u in U.

    Args:
        system: the controlled system.
        barriers: one or more :class:`HOCBF` written for ``system``.
        bounds: the input box U (size n_controls).
        solver: QP backend name (``"daqp"`` default; see ``hocbf.qp.available_solvers``).
        on_infeasible: ``"fallback"`` (default) returns the bounded input that minimises
            the worst (row-normalised) violation of the barrier conditions, choosing among
            those the one closest to u_nom, with ``info["fallback"] = True``;
            ``"raise"`` raises :class:`InfeasibleQPError` carrying the QP.
    """

    def __init__(
        self,
        system: ControlAffineSystem,
        barriers: HOCBF | Sequence[HOCBF],
        bounds: InputBounds,
        solver: str = "daqp",
        on_infeasible: OnInfeasible | str = OnInfeasible.FALLBACK,
    ) -> None:
        self.system = system
        self.barriers = (barriers,) if isinstance(barriers, HOCBF) else tuple(barriers)
        if not self.barriers:
            raise ValueError("HOCBFFilter needs at least one barrier")
        for b in self.barriers:
            if not isinstance(b, HOCBF):
                raise TypeError(f"barriers must be HOCBF objects, got {type(b).__name__}")
            if b.system is not system:
                raise ValueError(f"barrier '{b.name}' was built for another system")
        check_bounds(system, bounds)
        self.bounds = bounds
        self.solver = solver
        self.on_infeasible = OnInfeasible.parse(on_infeasible)
        self._H = np.eye(system.n_controls)
        self._names = tuple(f"hocbf:{b.name}" for b in self.barriers)

    def build_qp(self, t: float, x: Any, u_nom: Any) -> QP:
        """The QP (13) at time t [s], state x (n,), nominal input u_nom (q,)."""
        rows = [b.constraint(x) for b in self.barriers]
        A = np.array([a for a, _ in rows])
        c = np.array([c for _, c in rows])
        lower, upper = self.bounds.at(t)
        return QP(self._H, -u_nom, A, c, lower, upper, self._names)

    def solve(self, t: float, x: Any, u_nom: Any) -> FilterResult:
        """Filter u_nom (q,) at time t [s] and state x (n,)."""
        x = as_vector(x, self.system.n_states, "x")
        u_nom = checked_nominal(u_nom, self.system.n_controls)
        qp = self.build_qp(t, x, u_nom)
        solution = solve_qp(qp, self.solver)
        info = {"b": np.array([b.value(x) for b in self.barriers])}
        return interpret(qp, solution, self.on_infeasible, info)


def check_bounds(system: ControlAffineSystem, bounds: InputBounds) -> None:
    if not isinstance(bounds, InputBounds):
        raise TypeError(f"bounds must be an InputBounds, got {type(bounds).__name__}")
    if bounds.size != system.n_controls:
        raise DimensionError(
            f"bounds have {bounds.size} entries but system '{system.name}' has "
            f"{system.n_controls} inputs"
        )


def checked_nominal(u_nom: Any, n_controls: int) -> np.ndarray:
    u = as_vector(u_nom, n_controls, "u_nom")
    if not np.isfinite(u).all():
        raise ValueError(f"u_nom must be finite, got {u}")
    return u


def interpret(
    qp: QP, solution: QPSolution, policy: OnInfeasible, info: dict[str, Any]
) -> FilterResult:
    """Turn a verified QP answer into a FilterResult, applying the infeasibility policy."""
    info = {**info, "solver_reason": solution.reason}
    if solution.status is QPStatus.OPTIMAL and solution.u is not None:
        # The residual is verified <= PRIMAL_TOL; clipping removes only that round-off.
        u = np.clip(solution.u, qp.lower, qp.upper)
        info.update(residual=solution.residual, fallback=False, worst_violation=0.0)
        return FilterResult(u, QPStatus.OPTIMAL, info)
    if policy is OnInfeasible.RAISE and solution.status is QPStatus.INFEASIBLE:
        raise InfeasibleQPError(
            f"safety-filter QP is infeasible (certified): {solution.reason}", qp, solution
        )
    u, worst = closest_least_violation(qp)
    info.update(residual=float("nan"), fallback=True, worst_violation=float(worst))
    return FilterResult(u, solution.status, info)
