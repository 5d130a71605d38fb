"""The robust HOCBF row: a barrier's chain and last row under the robust terms.

:class:`Robustness` holds the terms a filter was given (a bounded :class:`Disturbance`, an
:class:`ISSf` term, a :class:`SampledData` margin); :class:`RobustBarrier` is a HOCBF seen
through them, with the same attributes (``a_expr``, ``c_expr``, ``psi_exprs``, ...) so that
the feasibility constraint of Theorem 1 is built from it unchanged (b_F from the robust
row). Written in the barrier's own symbols plus ``w`` = [d_hat (m); e (m)], the disturbance
block (constants [0; bound] unless the disturbance is estimated).

Matched disturbance, x' = f + g (u + d). For relative degree m, L_g psi_i = L_g L_f^i b = 0
for i < m - 1 (the definition of m; the class-K terms of psi_i only hold lower psi_j), so d
reaches only the last derivative: psi_{m-1}' = L_f psi_{m-1} + a (u + d), a = L_g L_f^{m-1} b.
For every admissible d, psi_{m-1}' + alpha_m(psi_{m-1}) >= 0 holds iff

    a @ u >= c + |a| . bound            (estimated: c - a . d_hat + |a| . e).

Unmatched, x' = f + g u + d: every level sees d. The robust chain is

    psi_0 = b,  psi_i = L_f psi_{i-1} - |grad psi_{i-1}| . bound + alpha_i(psi_{i-1}),

(estimated: + grad psi_{i-1} . d_hat - |grad psi_{i-1}| . e), and the row is
a @ u >= c with a = L_g psi_{m-1}, c = -(L_f psi_{m-1} - |grad psi_{m-1}| . bound +
alpha_m(psi_{m-1})). Along any admissible d, psi_{i-1}' = L_f psi_{i-1} + grad psi_{i-1} . d
>= psi_i - alpha_i(psi_{i-1}) for i < m, and the row gives psi_{m-1}' >= -alpha_m(psi_{m-1}):
psi_{m-1} >= 0, ..., psi_0 = b >= 0 are forward invariant (the HOCBF argument; |.| is
Lipschitz, so the chain holds almost everywhere along a trajectory, which the comparison
lemma needs). The chain must keep u out of psi_0..psi_{m-2} (checked, RelativeDegreeError).

Then ISSf adds |a|^2 / epsilon(psi_{m-1}) and the sampled-data margin L v dt to c.

A row on any scalar V(x) (a braking function, a sampled value along a backup flow, a chain
level written by the filter itself) is :func:`robust_row`: V' = grad V (f + g u) + v . d,
v = the row's u-coefficient a (matched: d enters where u does) or grad V (unmatched), so
the row holds for every admissible d iff a @ u >= c - min_d v . d = c + |v| . bound. It
needs no relative degree: where a vanishes (part of the set), a matched d adds nothing
there and an unmatched one still gets its margin. :class:`RobustBarrier` states its rows
through it; :func:`worst_rate` is the margin of a chain level.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.barrier import HOCBF
from hocbf.core.disturbance import Disturbance
from hocbf.core.issf import ISSf
from hocbf.core.sampled_data import SampledData
from hocbf.core.symbolic import is_structurally_zero
from hocbf.core.system import ControlAffineSystem, function_name
from hocbf.errors import ArgumentTypeError, DimensionError, RelativeDegreeError


def worst_rate(dist: Disturbance | None, expr: ca.SX, x: ca.SX, g: ca.SX, w: Any) -> ca.SX:
    """min over the admissible d of d's part of d/dt expr(x): v = (d expr/dx) g (1, q) when
    matched, d expr/dx (1, n) when unmatched; 0 without a disturbance. ``x`` (n, 1) the
    symbols d acts on, ``g`` (n, q) the input matrix in them, ``w`` = [d_hat; e]."""
    if dist is None:
        return ca.SX(0.0)
    grad = ca.jacobian(expr, x)
    return dist.worst(ca.mtimes(grad, g) if dist.matched else grad, w)


def robust_row(
    dist: Disturbance | None, a: Any, c: Any, w: Any, gradient: Any = None
) -> tuple[Any, Any]:
    """(a, c') of the row a @ u >= c on a scalar V, robust to ``dist``: c' = c - min_d v . d.

    Args:
        a: (1, q) or (q, 1): the row's coefficient of the plant's u (it may vanish).
        c: the row's constant. w: [d_hat; e] (symbols or :meth:`Disturbance.values`).
        gradient: (1, n) d V / dx, read only for an unmatched disturbance (v = gradient);
            matched, v = a.
    """
    if dist is None:
        return a, c
    if dist.matched:
        return a, c - dist.worst(a, w)
    if gradient is None:
        raise ValueError("robust_row: an unmatched disturbance needs the row's gradient")
    return a, c - dist.worst(gradient, w)


@dataclass(frozen=True)
class Robustness:
    """The robust terms of a filter (each None when not asked for)."""

    disturbance: Disturbance | None = None
    issf: ISSf | None = None
    sampled_data: SampledData | None = None

    @classmethod
    def checked(
        cls, system: ControlAffineSystem, disturbance: Any, issf: Any, sampled_data: Any
    ) -> Robustness:
        """The three arguments of a filter, type- and size-checked against ``system``."""
        for name, value, kind in (
            ("disturbance", disturbance, Disturbance),
            ("issf", issf, ISSf),
            ("sampled_data", sampled_data, SampledData),
        ):
            if value is not None and not isinstance(value, kind):
                raise ArgumentTypeError(
                    f"{name} must be a hocbf.{kind.__name__} or None, got {value!r}"
                )
        if disturbance is not None:
            disturbance.check(system)
        if sampled_data is not None and sampled_data.size not in (None, system.n_states):
            raise DimensionError(
                f"SampledData has {sampled_data.size} per-component constants, system "
                f"'{system.name}' has {system.n_states} states"
            )
        return cls(disturbance, issf, sampled_data)

    @property
    def empty(self) -> bool:
        return self.disturbance is None and self.issf is None and self.sampled_data is None

    @property
    def n_w(self) -> int:
        """Size of the disturbance block w = [d_hat; e] (0 without a disturbance)."""
        return 0 if self.disturbance is None else 2 * self.disturbance.size

    def disturbance_only(self) -> Robustness:
        """The disturbance alone: what a row other than the HOCBF row (b_D's) carries."""
        return Robustness(self.disturbance)


class RobustBarrier:
    """``barrier`` under ``robust``: its robust chain, row and Functions.

    Args:
        barrier: a :class:`HOCBF` (or a view with its attributes, e.g. a closed-form b_D).
        robust: the terms. w: the (n_w, 1) symbol of the disturbance block to write in
            (shared by the views of one filter part); a new one when None.
        row_terms: add the ISSf term and the sampled-data margin (True for the HOCBF row
            that is in the QP; False for a source row, b_D's, that only feeds b_F).

    Attributes: ``a_expr`` (q, 1), ``c_expr``, ``psi_exprs`` (robust), ``w``; every other
    attribute is the barrier's. ``constraint_function``: (t, x, p, delta, w) -> (a, c);
    ``psi_function``: (t, x, p, delta, w) -> psi (m, 1).
    """

    def __init__(
        self, barrier: Any, robust: Robustness, w: ca.SX | None = None, row_terms: bool = True
    ) -> None:
        self._barrier, self.robust = barrier, robust
        self.w = ca.SX.sym("w", robust.n_w) if w is None else w
        system, m = barrier.system, barrier.relative_degree
        dist = robust.disturbance
        psi, a, c = list(barrier.psi_exprs), barrier.a_expr, barrier.c_expr
        if dist is not None and dist.matched:
            a, c = robust_row(dist, a, c, self.w)
        elif dist is not None:
            psi, a, c = self._unmatched_chain(dist)
        if row_terms and robust.issf is not None:
            c = c + robust.issf.term(a, psi[m - 1])
        if row_terms and robust.sampled_data is not None:
            c = c + robust.sampled_data.margin
        self.psi_exprs, self.a_expr, self.c_expr = psi, a, c
        inputs = [barrier.t, system.x, barrier.p, barrier.delta, self.w]
        name = barrier.name
        self.constraint_function = ca.Function(
            function_name(name, "robust_constraint"), inputs, [a, c]
        )
        self.psi_function = ca.Function(
            function_name(name, "robust_psi"), inputs, [ca.vertcat(*psi)]
        )

    def __getattr__(self, name: str) -> Any:
        return getattr(self._barrier, name)

    def rate_worst(self, expr: ca.SX) -> ca.SX:
        """min over the admissible d of d's part of d/dt expr (0 without a disturbance)."""
        system = self._barrier.system
        return worst_rate(self.robust.disturbance, expr, system.x, system.g_expr, self.w)

    def _unmatched_chain(self, dist: Disturbance) -> tuple[list[ca.SX], ca.SX, ca.SX]:
        bar = self._barrier
        system, m = bar.system, bar.relative_degree
        delta, alphas = bar.delta, bar.alphas
        if m == 1:  # the row's own c (a closed-form b_D keeps its closed form)
            grad = ca.jacobian(bar.b_expr, system.x)
            a, c = robust_row(dist, bar.a_expr, bar.c_expr, self.w, grad)
            return [bar.b_expr], a, c
        psi = [bar.b_expr]
        for i in range(1, m):
            prev = psi[-1]
            step = bar.lie_f(prev) + self.rate_worst(prev) + delta[i - 1] * alphas[i - 1](prev)
            psi.append(step)
        for i, level in enumerate(psi[:-1]):
            self._check_no_input(level, i)
        last = psi[-1]
        a = system.lie_g(last).T
        c = -(bar.lie_f(last) + self.rate_worst(last) + delta[m - 1] * alphas[m - 1](last))
        return psi, a, c

    def _check_no_input(self, level: ca.SX, i: int) -> None:
        """u must not reach psi_i (i < m - 1) of the robust chain: else it is no HOCBF chain."""
        bar = self._barrier
        Lg = bar.system.lie_g(level)
        if is_structurally_zero(Lg):
            return
        fixed = ca.vertcat(self.w, bar.delta)  # the check reads (t, x, p) only
        at = ca.substitute(level, fixed, ca.DM.ones(fixed.numel()))
        samples = np.random.default_rng(0).standard_normal((16, bar.system.n_states))
        if not HOCBF._numerically_zero(bar, at, samples):
            raise RelativeDegreeError(
                f"barrier '{bar.name}': under an unmatched disturbance the robust chain's "
                f"psi_{i} depends on u (its margin |grad psi| . bound does), so the robust "
                f"HOCBF of relative degree {bar.relative_degree} is not defined; use a matched "
                "disturbance or a barrier whose gradient norm does not reach the inputs"
            )

    def __repr__(self) -> str:
        return f"RobustBarrier({self._barrier.name!r}, {self.robust})"
