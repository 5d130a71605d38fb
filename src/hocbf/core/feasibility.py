"""The feasibility constraint b_F of a HOCBF under box input bounds (paper eqs. 14-19).

For a HOCBF row a(x) @ u >= c(x) (a = L_g L_f^{m-1} b, -c = L_f^m b + S + alpha_m), eq. (18)
reads  b_F = L_f^m b + S + alpha_m(psi_{m-1}) - u_l  with
u_l = sum_i min(-a_i u_min_i, -a_i u_max_i), which is

    b_F(x, t) = -c(x) + sum_i max(a_i u_min_i(t), a_i u_max_i(t))
              = max over the box of a @ u, minus c:

b_F >= 0 exactly when the HOCBF row and the box have a common point. The energy-barrier
literal form (54) flips the sign of the box term (PAPER-NOTES item 2); it is offered as
``FeasibilityForm.EQ54``.

The max terms are differentiated branch-wise (PAPER-NOTES item 3): the branch is picked by
the sign of a_i (u_max when a_i >= 0); at a_i = 0 both branches give the same value, and a
round-off-sized a_i is a tie that takes u_max (:mod:`hocbf.core.ties`, one rule).
"""

from __future__ import annotations

import enum

import casadi as ca

from hocbf.core.barrier import HOCBF
from hocbf.core.smooth_box import check_eps, smooth_reach
from hocbf.core.ties import tied_expr, upper_branch_expr


class FeasibilityForm(enum.Enum):
    """Which sign the box term of b_F carries."""

    EQ18 = "eq18"  # b_F = -c + max_u a.u : the generic derivation (default)
    EQ54 = "eq54"  # b_F = -c - max_u a.u : eq. (54) as printed, stricter


class FeasibilityConstraint:
    """b_F of a source HOCBF and its own relative-degree-one CBF terms (eq. 19).

    The total time derivative is  d/dt b_F = L_f b_F + L_g b_F u + d_t b_F, where d_t b_F
    comes from the rate of time-varying bounds (zero for constant bounds).

    Attributes (SX, in ``source.system.x``, ``source.delta`` and the bound symbols
    ``lower``, ``upper``, ``lower_rate``, ``upper_rate``, each (q, 1)):
        b_F_expr, Lf_b_F_expr, Lg_b_F_expr (q, 1), dt_b_F_expr.
    """

    def __init__(
        self,
        source: HOCBF,
        form: FeasibilityForm = FeasibilityForm.EQ18,
        smooth_eps: float | None = None,
    ) -> None:
        """``smooth_eps``: None for eq. (18)'s box term; eps > 0 (units of a) for the smooth
        under-approximation of :mod:`hocbf.core.smooth_box` (b_F smooth, never above)."""
        self.source = source
        self.form = FeasibilityForm(form)
        self.smooth_eps = check_eps(smooth_eps)
        if self.smooth_eps is not None and self.form is not FeasibilityForm.EQ18:
            raise ValueError("smooth_eps under-approximates eq. (18)'s box term: use form=eq18")
        system = source.system
        q = system.n_controls
        self.lower = ca.SX.sym("u_min", q)
        self.upper = ca.SX.sym("u_max", q)
        self.lower_rate = ca.SX.sym("u_min_dot", q)
        self.upper_rate = ca.SX.sym("u_max_dot", q)
        a = source.a_expr
        # a source that knows some of its own derivatives (the closed-form energy row)
        # states c in an open symbol and differentiates b_F by the chain rule
        c = getattr(source, "c_open", source.c_expr)
        reach = 0
        reach_rate = 0
        upper_branch = upper_branch_expr(a, c, self.lower, self.upper)
        for i in range(q):
            up = upper_branch[i]
            reach += a[i] * ca.if_else(up, self.upper[i], self.lower[i])
            reach_rate += a[i] * ca.if_else(up, self.upper_rate[i], self.lower_rate[i])
        if self.smooth_eps is not None:
            reach = smooth_reach(a, self.lower, self.upper, self.smooth_eps)
            reach_rate = smooth_reach(a, self.lower_rate, self.upper_rate, self.smooth_eps)
        sign = 1.0 if self.form is FeasibilityForm.EQ18 else -1.0
        b_F = -c + sign * reach
        # d/dt through the bounds: the branch choice is frozen, the bound values move.
        dt_b_F = sign * reach_rate
        if hasattr(source, "c_open"):
            self.b_F_expr, self.dt_b_F_expr = source.close(b_F), source.close(dt_b_F)
            self.Lf_b_F_expr, Lg = source.lie(b_F)
        else:
            self.b_F_expr, self.dt_b_F_expr = b_F, dt_b_F
            self.Lf_b_F_expr, Lg = source.lie_f(b_F), system.lie_g(b_F)
        self.Lg_b_F_expr = Lg.T
        self._sign = sign
        self.tied_expr = tied_expr(a, source.c_expr, self.lower, self.upper)

    def branch_switches(self) -> tuple[ca.SX, ca.SX]:
        """What changes when a tied input i takes u_min_i instead of u_max_i: (d_drift (q, 1),
        d_Lg (q, q), row i for input i) of L_f b_F + d_t b_F and L_g b_F. b_F's value moves
        by at most the tie tolerance there and is kept. For ``b_F_ties="best"``."""
        if self.smooth_eps is not None:
            raise ValueError("the smooth box term has no branches to choose among")
        a, system = self.source.a_expr, self.source.system
        d_drift, d_Lg = [], []
        for i in range(a.shape[0]):
            step = self._sign * (self.lower[i] - self.upper[i])
            rate = self._sign * a[i] * (self.lower_rate[i] - self.upper_rate[i])
            d_drift.append(step * self.source.lie_f(a[i]) + rate)
            d_Lg.append(step * system.lie_g(a[i]))
        return ca.vertcat(*d_drift), ca.vertcat(*d_Lg)

    @property
    def bound_symbols(self) -> list[ca.SX]:
        return [self.lower, self.upper, self.lower_rate, self.upper_rate]

    def __repr__(self) -> str:
        eps = "" if self.smooth_eps is None else f", smooth_eps={self.smooth_eps:g}"
        return f"FeasibilityConstraint(source={self.source.name!r}, form={self.form.value}{eps})"
