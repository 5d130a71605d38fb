"""Baseline: the backup (implicit) CBF of Gurriet, Chen, Ames et al.: rows along the flow
of a backup controller, with its sensitivities, and the backup-set row at the horizon.

The backup flow phi(tau, x) of x' = f(x) + g(x) u_b(x) is unrolled in the CasADi graph
(RK4, N samples over the horizon T), and its sensitivity Q(tau) = d phi(tau, x) / dx is
the graph's Jacobian, so every driver (solve, rollout, the C export) evaluates the same
expressions. With h_j the safety constraints and h_B the backup set:

    d/dt h_j(phi(tau_i, x)) = grad h_j(phi_i) Q_i (f(x) + g(x) u) >= -alpha(h_j(phi_i)),  i = 1..N
    d/dt h_B(phi(T, x))     = grad h_B(phi_N) Q_N (f(x) + g(x) u) >= -alpha_B(h_B(phi_N))

With ``disturbance=`` each of these rows is made robust by the one statement
:func:`hocbf.core.robust_row.robust_row`: V_i(x) = h_j(phi(tau_i, x)) is a function of the
current state, d acts on x' now, so d's part of V_i' is v . d with v = grad V_i g = the
row's u-coefficient (matched) or grad V_i = grad h_j(phi_i) Q_i (unmatched): d reaches the
prediction through the flow's sensitivity Q_i.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from typing import Any

import casadi as ca

from hocbf.core.bounds import InputBounds
from hocbf.core.class_k import Linear, check_class_k
from hocbf.core.compiled import CompileMode
from hocbf.core.disturbance import Disturbance
from hocbf.core.robust_row import robust_row
from hocbf.core.symbolic import to_sx
from hocbf.core.system import ControlAffineSystem, function_name
from hocbf.errors import ArgumentTypeError, DimensionError
from hocbf.filters.base import SafetyFilter, checked_flag, positive, robust_repr
from hocbf.filters.result import OnInfeasible
from hocbf.filters.robust_rows import disturbance_inputs
from hocbf.filters.step import QPBuilder


class BackupCBFFilter(SafetyFilter):
    """min 1/2 (u - u_nom)' W (u - u_nom)  s.t.  the N n_h flow rows and the backup-set
    row above,  u in U.

    Assumes: the backup set S_B = {h_B >= 0} is forward invariant under u_b and inside
    {h >= 0}, and u_b(x) lies in U (``info["backup_in_box"]`` checks it at x). Certified
    set: the implicit safe set S_I = {x : h_j(phi(tau_i, x)) >= 0 for every sample,
    h_B(phi(T, x)) >= 0} (``info["h_implicit"]`` = the least of those values, >= 0 on
    S_I). There u = u_b(x) satisfies every row to the accuracy of the sampling (the rows
    are the derivatives of the sampled values along the flow), so the QP is feasible on
    S_I up to that error; between samples and between RK4 nodes nothing is checked.

    Cost: N n_h + 1 rows per step (the pendulum example: 101) and the unrolled flow with
    its Jacobian in the step (N RK4 steps of the closed loop, differentiated).

    Args:
        system, bounds, solver, on_infeasible, compile, weight: see
            :class:`~hocbf.filters.base.SafetyFilter`.
        h: callable x -> scalar or (n_h,) CasADi expression, safe where every entry >= 0.
        backup_controller: callable x -> (q,) CasADi expression u_b(x) (CasADi ops only).
        horizon: T [s], finite > 0. backup_set: callable x -> scalar h_B, S_B = {h_B >= 0}.
        n_samples: N >= 1 samples tau_i = i T / N (one RK4 step of T / N between them,
            ``substeps`` steps with ``substeps`` > 1).
        alpha, alpha_backup: extended class-K functions of the rows [1/s] (default
            Linear(1.0); alpha_backup defaults to alpha).
        disturbance: a :class:`hocbf.Disturbance` the rows must reject, or None. Every
            row's constant gets + |v_i| . bound (estimated: - v_i . d_hat + |v_i| . e), the
            exact worst case of d in V_i' at x (v_i above). What it guarantees: while the
            robust QP stays feasible, every sampled V_i >= 0 (and h_B(phi(T, x)) >= 0) is
            forward invariant for every admissible d, so h >= 0 at the samples of the
            predicted backup flow (between samples as without d: the sampling gap stays).
            What it does not: feasibility. The argument that u_b keeps S_I (the flow's
            time shift) fails under d, nothing here makes S_B robustly invariant, and the
            margin is no bound on how far the disturbed backup flow strays from the
            predicted one; infeasible steps are certified and reported as usual.

    ``info`` per step: ``b`` (n_h,) h at x, ``h_implicit``, ``h_backup`` (h_B at phi(T)),
    ``backup_in_box`` and the common entries.
    """

    def __init__(
        self,
        system: ControlAffineSystem,
        h: Callable[[ca.SX], Any],
        backup_controller: Callable[[ca.SX], Any],
        bounds: InputBounds,
        horizon: float,
        *,
        backup_set: Callable[[ca.SX], Any],
        n_samples: int = 50,
        substeps: int = 1,
        include_start: bool = False,
        decay_weight: float | None = None,
        alpha: Any = None,
        alpha_backup: Any = None,
        name: str = "backup",
        solver: str = "daqp",
        on_infeasible: OnInfeasible | str = OnInfeasible.FALLBACK,
        compile: CompileMode | str = "auto",
        weight: Any = None,
        disturbance: Disturbance | None = None,
    ) -> None:
        super().__init__(
            system, bounds, weight, solver, on_infeasible, compile, "backup_qp", disturbance
        )
        self.horizon = positive("horizon", horizon)
        self.n_samples = _count("n_samples", n_samples)
        self.substeps = _count("substeps", substeps)
        self.include_start = checked_flag("include_start", include_start)
        self.decay_weight = None if decay_weight is None else positive("decay_weight", decay_weight)
        self.alpha = check_class_k(Linear(1.0) if alpha is None else alpha, "alpha")
        self.alpha_backup = (
            self.alpha if alpha_backup is None else check_class_k(alpha_backup, "alpha_backup")
        )
        self.barrier_name = name
        x, q = system.x, system.n_controls
        hs = _expression(h, x, "h", None, "at least one entry")
        h_b = _expression(backup_set, x, "backup_set", 1, "a scalar")
        u_b = _expression(
            backup_controller, x, "backup_controller", q, f"shape ({q},), one per input"
        )
        self.n_constraints = hs.numel()
        h_fn = ca.Function("h", [x], [hs])
        hb_fn = ca.Function("h_B", [x], [h_b])
        closed = ca.Function("backup_field", [x], [system.f_expr + ca.mtimes(system.g_expr, u_b)])
        step = self.horizon / (self.n_samples * self.substeps)
        phi, values = x, [hs] if include_start else []
        for _ in range(self.n_samples):
            for _ in range(self.substeps):
                phi = _rk4(closed, phi, step)
            values.append(h_fn(phi))
        values.append(hb_fn(phi))
        values = ca.vertcat(*values)
        # J = d values / dx: grad h(phi_i) Q_i by the chain rule through the unrolled flow
        J = ca.jacobian(values, x)
        lo, hi = ca.SX.sym("lo", q), ca.SX.sym("hi", q)
        outside = ca.mmax(ca.vertcat(0.0, lo - u_b, u_b - hi))
        self._terms = ca.Function(
            function_name(name, "backup_terms"), [x, lo, hi],
            [values, J, system.f_expr, system.g_expr, hs, outside],
        )  # fmt: skip
        self._freeze()

    def add_terms(self, builder: QPBuilder) -> None:
        s = builder.sym
        values, J, f, g, hs, outside = self._terms(s.x, s.lower, s.upper)
        A, drift = ca.mtimes(J, g), ca.mtimes(J, f)
        dist, w = self.disturbance, disturbance_inputs(builder, self.robustness)
        k, m = values.numel(), self.n_constraints
        j = None
        if self.decay_weight is not None:  # omega >= 0 scales every alpha, cost (omega - 1)^2
            w = self.decay_weight
            j = builder.add_variables(1, 0.0, ca.inf, w, -w)
            builder.post("omega", "float", lambda z: z[builder.q + j], scalar=True)
        for i in range(k):
            alpha = (self.alpha_backup if i == k - 1 else self.alpha)(values[i])
            sample = i // m + (0 if self.include_start else 1)
            label = "backup_set" if i == k - 1 else f"flow{sample}.{i % m}"
            c = -drift[i] if j is not None else -alpha - drift[i]
            a, c = robust_row(dist, A[i, :], c, w, J[i, :])
            if j is None:
                builder.add_row(a, c, f"backup:{label}")
            else:
                builder.add_row(a, c, f"backup:{label}", w={j: alpha})
        builder.per_barrier("b", hs, masked=False)
        builder.diag.add("h_implicit", ca.mmin(values), scalar=True)
        builder.diag.add("h_backup", values[k - 1], scalar=True)
        builder.diag.add("backup_in_box", outside <= 1e-12, "bool", scalar=True)

    def __repr__(self) -> str:
        return (
            f"BackupCBFFilter({self.barrier_name!r}, horizon={self.horizon:g}, "
            f"n_samples={self.n_samples}, substeps={self.substeps}, solver={self.solver!r}"
            f"{robust_repr(self)})"
        )


def _rk4(field: ca.Function, x: ca.SX, h: float) -> ca.SX:
    k1 = field(x)
    k2 = field(x + h / 2 * k1)
    k3 = field(x + h / 2 * k2)
    k4 = field(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _expression(fn: Any, x: ca.SX, name: str, size: int | None, want: str) -> ca.SX:
    """fn(x) as an SX column of ``size`` entries (any size >= 1 when None), x its only symbol."""
    if not callable(fn):
        raise ArgumentTypeError(f"{name} must be a callable x -> CasADi expression, got {fn!r}")
    expr = ca.vec(to_sx(fn(x), f"{name}(x)"))
    if (size is not None and expr.numel() != size) or expr.numel() == 0:
        raise DimensionError(f"{name}(x) must return {want}, got {expr.numel()} entries")
    free = set(v.name() for v in ca.symvar(expr)) - set(v.name() for v in ca.symvar(x))
    if free:
        raise DimensionError(f"{name}(x) depends on symbols other than x: {sorted(free)}")
    return expr
