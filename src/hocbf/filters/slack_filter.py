"""Baseline: the HOCBF-QP (13) with every barrier row softened by a penalised slack."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca

from hocbf.core.barrier import HOCBF
from hocbf.core.bounds import InputBounds
from hocbf.core.compiled import CompileMode
from hocbf.core.disturbance import Disturbance
from hocbf.core.issf import ISSf
from hocbf.core.sampled_data import SampledData
from hocbf.core.system import ControlAffineSystem
from hocbf.filters.base import (
    SafetyFilter,
    checked_barriers,
    nonnegative,
    positive,
    robust_repr,
)
from hocbf.filters.result import OnInfeasible
from hocbf.filters.robust_rows import check_block_name, hocbf_row
from hocbf.filters.step import QPBuilder
from hocbf.qp import PRIMAL_TOL
from hocbf.qp.measure import unit_rows, worst_violation

DEFAULT_PENALTY = 1e8
"""Default slack penalty [u^2 / row^2]; see :class:`SlackHOCBFFilter`."""


def worst_scaled_violation(rows: list[tuple[ca.SX, ca.SX]], u: ca.SX) -> ca.SX:
    """max(0, max_i c_i / s_i - (a_i / s_i) @ u), s_i the row scale
    (:func:`hocbf.qp.measure.row_scale`: ||a_i||_inf, or 1 for a zero row): the QP
    layer's measure (:mod:`hocbf.qp.measure`) of u (q,) on the rows (a_i (1, q), c_i)."""
    A = ca.vertcat(*(ca.reshape(a, 1, a.numel()) for a, _ in rows))
    c = ca.vertcat(*(c for _, c in rows))
    return worst_violation(*unit_rows(A, c), u)


class SlackHOCBFFilter(SafetyFilter):
    """min 1/2 (u - u_nom)' W (u - u_nom) + 1/2 penalty * sum_i s_i^2
    s.t.  a_i @ u + s_i >= c_i,  s_i >= 0,  u in U.

    The plain QP (13) with each barrier's HOCBF row softened: feasible whenever the box
    is non-empty (take s_i large), so the paper's infeasibility never occurs; the price
    is that condition (9) may be violated.

    The penalty. s_i is in the units of row i (those of c_i: for a relative-degree-2
    barrier on a position, [b] / s^2), so ``penalty`` is in [u]^2 / [row]^2. When the box
    is not binding and one row is active, the QP leaves the fraction
    1 / (1 + penalty * ||a_i||^2) of the needed correction r_i = c_i - a_i @ u_nom as
    slack (a quadratic penalty is never exact: the row is relaxed slightly even where
    QP (13) is feasible). The default 1e8 makes that fraction <= 1e-6 for ||a_i|| >= 0.1.
    When the box binds, u goes to the box and s_i takes what the box cannot do.

    A step is *relaxed* when the returned u violates some barrier's condition (9) by more
    than ``relax_tol``, measured like the QP verification: (c_i - a_i @ u) divided by
    the row scale ||a_i||_inf, or 1 for a zero row (hocbf.qp.verify's measure). Default
    PRIMAL_TOL = 1e-6.

    Args:
        system, bounds, solver, on_infeasible, compile, weight: see
            :class:`~hocbf.filters.base.SafetyFilter`.
        barriers: one or more :class:`HOCBF` written for ``system``.
        penalty: weight of sum s_i^2 (finite, > 0).
        relax_tol: tolerance (>= 0) of ``info["relaxed"]``.
        disturbance, issf, sampled_data: the robust terms of every (softened) HOCBF row
            (docs/robustness.md).

    ``info`` per step: ``b`` (N,), ``slack`` (N,) the s_i of the QP [row units],
    ``relaxed`` (bool), ``hocbf_violation`` (worst scaled violation of the plain rows by
    u, >= 0) and the common entries.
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
        weight: Any = None,
        *,
        disturbance: Disturbance | None = None,
        issf: ISSf | None = None,
        sampled_data: SampledData | None = None,
    ) -> None:
        super().__init__(
            system, bounds, weight, solver, on_infeasible, compile, "slack_qp",
            disturbance, issf, sampled_data,
        )  # fmt: skip
        self.barriers = checked_barriers(barriers, system, "SlackHOCBFFilter", HOCBF)
        check_block_name(self.barriers, self.robustness)
        self.penalty = positive("penalty", penalty)
        self.relax_tol = nonnegative("relax_tol", relax_tol)
        self._freeze()

    def add_terms(self, builder: QPBuilder) -> None:
        q, N = builder.q, len(self.barriers)
        j0 = builder.add_variables(N, 0.0, ca.inf, self.penalty, 0.0)
        rows = []
        for i, bar in enumerate(self.barriers):
            t, x, p = builder.barrier_args(bar)
            a, c, _ = hocbf_row(builder, bar, self.robustness)
            builder.add_row(a, c, f"soft_hocbf:{bar.name}", w={j0 + i: 1.0})
            builder.per_barrier("b", bar.value_function(t, x, p), masked=False)
            rows.append((a, c))
        relax_tol = self.relax_tol

        def violation(z: ca.SX) -> ca.SX:
            return worst_scaled_violation(rows, z[:q])

        builder.post("slack", "float", lambda z: z[q + j0 : q + j0 + N])
        builder.post("hocbf_violation", "float", violation, scalar=True)
        builder.post("relaxed", "bool", lambda z: violation(z) > relax_tol, scalar=True)

    def __repr__(self) -> str:
        names = [b.name for b in self.barriers]
        return (
            f"SlackHOCBFFilter(barriers={names}, penalty={self.penalty:g}, "
            f"relax_tol={self.relax_tol:g}, solver={self.solver!r}{robust_repr(self)})"
        )
