"""Baseline: the braking CBF of Breeden and Panagou (CDC 2021, "High relative degree control
barrier functions under input constraints") for a relative-degree-2 barrier.

The paper writes the safe set as h <= 0; here, as everywhere in hocbf, it is h >= 0, so
the braking term enters with a minus sign:

    H(x) = h(x) - min(h'(x), 0)^2 / (2 a_max)

is h while h' >= 0 and, while approaching (h' < 0), the least value h reaches when
braking at h'' = a_max until h' = 0. One first-order CBF row on H joins the QP.

With ``disturbance=`` the row on H is made robust by the one statement
:func:`hocbf.core.robust_row.robust_row` (docs/robustness.md): H is a function of x, so
its row needs no relative degree, and where h' >= 0 (L_g H = 0) a matched d adds nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca

from hocbf.core.barrier import HOCBF
from hocbf.core.bounds import InputBounds
from hocbf.core.class_k import Linear, check_class_k
from hocbf.core.compiled import CompileMode
from hocbf.core.disturbance import Disturbance
from hocbf.core.robust_row import robust_row
from hocbf.core.system import ControlAffineSystem, function_name
from hocbf.errors import ArgumentTypeError
from hocbf.filters.base import SafetyFilter, positive, robust_repr
from hocbf.filters.result import OnInfeasible
from hocbf.filters.robust_rows import disturbance_inputs
from hocbf.filters.step import QPBuilder


class BrakingCBFFilter(SafetyFilter):
    """min 1/2 (u - u_nom)' W (u - u_nom)  s.t.  H' = L_f H + L_g H u >= -alpha(H),  u in U.

    With d = min(h', 0) (h' = L_f h, since L_g h = 0):

        H' = h' - (d / a_max) (L_f^2 h + L_g L_f h u),

    so the row is  -(d / a_max) L_g L_f h u >= -alpha(H) - h' + (d / a_max) L_f^2 h.

    Smoothness, branch. The two branches of H are written as one expression through
    min(h', 0): H is C^1 (the braking term and its gradient vanish at h' = 0), so the row
    is continuous in x and no branch is chosen by a comparison. Where h' >= 0 the row
    does not contain u (0 u >= -alpha(h) - h'): it holds on {h >= 0} and is infeasible
    (certified) only outside the safe set.

    What a_max must satisfy. a_max > 0 must be a braking bound that the box guarantees:
    at every state of interest, some u in U gives h'' = L_f^2 h + L_g L_f h u >= a_max,
    i.e. L_f^2 h + max_{u in U} L_g L_f h u >= a_max (``info["braking_margin"]`` is that
    maximum minus a_max, >= 0 where the assumption holds at x). Then along the braking
    input H' = (-d)(h''/a_max - 1) >= 0, so the row is feasible on {H >= 0}: the
    certified set is {x : H(x) >= 0} (contained in {h >= 0}) wherever the bound holds. A
    larger a_max than the box gives shrinks nothing and certifies nothing: the filter
    then believes in braking it cannot do.

    Args:
        system, bounds, solver, on_infeasible, compile, weight: see
            :class:`~hocbf.filters.base.SafetyFilter`.
        h: callable x -> scalar CasADi expression, safe where h >= 0, relative degree 2.
        a_max: the braking bound on h'' ([h] / s^2), finite > 0.
        alpha: extended class-K function of the row on H (1/s), default Linear(1.0).
        name: the barrier's name (row and messages).
        disturbance: a :class:`hocbf.Disturbance` the row on H must reject, or None. The
            row gets  + |v| . bound  on its constant (estimated: - v . d_hat + |v| . e),
            v = L_g H = the row's u-coefficient (matched) or grad H (unmatched), the exact
            worst case of d in H' at x. Then {H >= 0} is forward invariant for every
            admissible d while the QP is feasible. Feasibility needs a_max to be a braking
            bound under the disturbance too: matched, L_f^2 h + max_{u in U} L_g L_f h u
            - |L_g L_f h| . bound >= a_max (``braking_margin`` stays the nominal one).
            Unmatched, the row on {h' >= 0} has no u and asks h' + alpha(h) >= |grad h| .
            bound there: near the boundary with h' ~ 0 no input can meet it (certified
            infeasible), a limit of H, not of the margin.

    ``info`` per step: ``b`` (h), ``H``, ``h_dot``, ``braking_margin`` and the common
    entries.
    """

    def __init__(
        self,
        system: ControlAffineSystem,
        h: Callable[[ca.SX], Any],
        bounds: InputBounds,
        a_max: float,
        alpha: Any = None,
        name: str = "braking",
        solver: str = "daqp",
        on_infeasible: OnInfeasible | str = OnInfeasible.FALLBACK,
        compile: CompileMode | str = "auto",
        weight: Any = None,
        *,
        disturbance: Disturbance | None = None,
    ) -> None:
        super().__init__(
            system, bounds, weight, solver, on_infeasible, compile, "braking_qp", disturbance
        )
        if not callable(h):
            raise ArgumentTypeError(f"h must be a callable x -> scalar, got {h!r}")
        self.a_max = positive("a_max", a_max)
        self.alpha = check_class_k(Linear(1.0) if alpha is None else alpha, "alpha")
        # the HOCBF checks the relative degree (a clear error names the detected one)
        self.barrier = HOCBF(system, h, [Linear(1.0), Linear(1.0)], name=name)
        x = system.x
        value = self.barrier.value_function(0.0, x, ca.SX(0, 1))
        h_dot = system.lie_f(value)
        terms = [value, h_dot, system.lie_f(h_dot), system.lie_g(h_dot)]
        if disturbance is not None and not disturbance.matched:  # grad H (1, n)
            terms.append(ca.jacobian(self._H(value, h_dot), x))
        self._terms = ca.Function(function_name(name, "braking_terms"), [x], terms)
        self._freeze()

    def _H(self, h: ca.SX, h_dot: ca.SX) -> ca.SX:
        return h - ca.fmin(h_dot, 0.0) ** 2 / (2.0 * self.a_max)

    def add_terms(self, builder: QPBuilder) -> None:
        h, h_dot, Lf2, LgLf, *grad_H = self._terms(builder.sym.x)
        d = ca.fmin(h_dot, 0.0)
        H = self._H(h, h_dot)
        a = -(d / self.a_max) * LgLf
        c = -self.alpha(H) - h_dot + (d / self.a_max) * Lf2
        w = disturbance_inputs(builder, self.robustness)
        a, c = robust_row(self.disturbance, a, c, w, *grad_H)
        builder.add_row(a, c, f"braking:{self.barrier.name}")
        lo, hi = builder.sym.lower, builder.sym.upper
        LgLf_col = ca.vec(LgLf)
        # max of h'' over the box (a zero coefficient adds 0, also on an infinite side)
        pick = ca.if_else(LgLf_col > 0, LgLf_col * hi, ca.if_else(LgLf_col < 0, LgLf_col * lo, 0))
        best = Lf2 + ca.sum1(pick)
        builder.per_barrier("b", h, masked=False)
        builder.diag.add("H", H, scalar=True)
        builder.diag.add("h_dot", h_dot, scalar=True)
        builder.diag.add("braking_margin", best - self.a_max, scalar=True)

    def __repr__(self) -> str:
        return (
            f"BrakingCBFFilter(barrier={self.barrier.name!r}, a_max={self.a_max:g}, "
            f"alpha={self.alpha}, solver={self.solver!r}{robust_repr(self)})"
        )
