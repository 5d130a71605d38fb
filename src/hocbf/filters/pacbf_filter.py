"""Baseline: the parameter-adaptive CBF (PACBF) of Xiao, Belta and Cassandras ("Adaptive
control barrier functions", IEEE TAC 67(5), 2022).

For h of relative degree m >= 2 the class-K term of level m-1 gets an adapted gain p_1,
a state with p_1' = nu (nu a decision variable of the QP), and the last level a gain p_2
chosen by the QP at each step:

    psi_i     = psi_{i-1}' + alpha_i(psi_{i-1})              i = 1 .. m-2
    psi_{m-1} = psi_{m-2}' + p_1 alpha_{m-1}(psi_{m-2})
    row:        psi_{m-1}' + p_2 alpha_m(psi_{m-1}) >= 0      (psi_{m-1}' contains nu)

p_1 is explicit state: the filter's system is the plant augmented with p' = nu
(:mod:`hocbf.filters.adapted_state`), so ``solve`` is a pure function of (t, (x, p_1),
(u_nom, nu_nom)) and ``simulate``/``rollout`` integrate p_1 with x.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.bounds import InputBounds
from hocbf.core.class_k import Linear, check_class_k
from hocbf.core.compiled import CompileMode
from hocbf.core.disturbance import Disturbance
from hocbf.core.robust_row import Robustness, robust_row, worst_rate
from hocbf.core.symbolic import is_structurally_zero, to_sx
from hocbf.core.system import ControlAffineSystem
from hocbf.errors import ArgumentTypeError, DimensionError, RelativeDegreeError
from hocbf.filters.adapted_state import GainStateController, augmented_box, augmented_system
from hocbf.filters.base import SafetyFilter, checked_weight, positive, robust_repr
from hocbf.filters.clf import CLF
from hocbf.filters.result import OnInfeasible
from hocbf.filters.robust_rows import disturbance_inputs
from hocbf.filters.step import QPBuilder

DEFAULT_P2_WEIGHT = 1e6
"""Default weight of (p_2 - p2_ref)^2 [u^2] (p_2 dimensionless), as OptimalDecayFilter's."""


class PACBFFilter(SafetyFilter):
    """min 1/2 (u - u_nom)' W (u - u_nom) + 1/2 nu_weight (nu - nu_ref)^2
           + 1/2 p2_weight (p_2 - p2_ref)^2 [+ slack terms]
    s.t.  the PACBF row above, p_2 >= 0, the gain rows, [the CLF rows], u in U.

    Gain rows (first-order CBFs on the state p_1, gain ``p_gain``):
    nu >= -p_gain (p_1 - p_min) and, with a finite p_max, nu <= p_gain (p_max - p_1), so
    p_1 stays in [p_min, p_max] (p_min >= 0 keeps p_1 alpha_{m-1} class K). With
    ``p_rate`` a relaxed CLF pulls p_1 back to ``p_ref``:
    2 (p_1 - p_ref) nu <= -p_rate (p_1 - p_ref)^2 + delta_p, delta_p >= 0, weight
    1/2 p_slack_weight delta_p^2. ``p2_weight=None`` fixes p_2 = p2_ref (no variable).

    Assumes: nothing beyond the HOCBF's; feasibility is improved, not certified (the
    paper's Theorem shows safety for a feasible QP sequence). Certified set: none.

    The filter's system (``flt.system``) is the augmented one: state (x, p_1) (n + 1),
    inputs (u, nu) (q + 1); ``flt.bounds`` is the box with nu in ``nu_bounds``. Run it as
    ``simulate(flt.system, flt.nominal(controller), flt, x0=flt.initial_state(x0), ...)``
    (likewise ``rollout``); ``traj.x[:, n]`` is p_1 and ``traj.u[:, q]`` is nu.

    Args:
        system: the plant. h: callable x -> scalar, safe where h >= 0, degree m >= 2.
        bounds: the plant's box U (q). alphas: m extended class-K functions
            (default Linear(1.0) each). p0: p_1 at the start (in [p_min, p_max]).
        nu_weight (> 0), nu_ref, nu_bounds: cost and box of nu [1/s].
        clf: an optional :class:`CLF` of the plant (the CLF-CBF QP's tracking term).
        solver, on_infeasible, compile: see :class:`~hocbf.filters.base.SafetyFilter`;
        weight: W (q, q) of the plant's input.

        disturbance: a :class:`hocbf.Disturbance` of the plant (matched: size q, in the
            plant's u; unmatched: size n, on the plant's x'; p_1' = nu is not disturbed),
            or None. Matched: d reaches only the last level, and the PACBF row gets
            + |a_u| . bound (a_u its plant-input coefficient). Unmatched: the chain is the
            robust one of docs/robustness.md with the adapted gain in place,
            psi_i = L_f psi_{i-1} - |grad_x psi_{i-1}| . bound + gain_i alpha_i(psi_{i-1}),
            and the row gets + |grad_x psi_{m-1}| . bound; a chain whose margins reach the
            inputs before level m-1 is refused (RelativeDegreeError). Both through the
            one statement :mod:`hocbf.core.robust_row`; safety holds for every admissible
            d along a feasible QP sequence, as the nominal PACBF's does for d = 0.

    ``info`` per step: ``b`` (1,), ``psi`` (m,), ``p1``; post: ``p2``, ``nu``.
    """

    def __init__(
        self,
        system: ControlAffineSystem,
        h: Callable[[ca.SX], Any],
        bounds: InputBounds,
        alphas: Sequence[Any] | None = None,
        p0: float = 1.0,
        p_min: float = 0.0,
        p_max: float = np.inf,
        p_gain: float = 1.0,
        nu_weight: float = 1.0,
        nu_ref: float = 0.0,
        nu_bounds: tuple[float, float] = (-np.inf, np.inf),
        p2_ref: float = 1.0,
        p2_weight: float | None = DEFAULT_P2_WEIGHT,
        p_rate: float | None = None,
        p_ref: float | None = None,
        p_slack_weight: float | None = 1e6,
        clf: CLF | None = None,
        name: str = "pacbf",
        solver: str = "daqp",
        on_infeasible: OnInfeasible | str = OnInfeasible.FALLBACK,
        compile: CompileMode | str = "auto",
        weight: Any = None,
        *,
        disturbance: Disturbance | None = None,
    ) -> None:
        if not isinstance(system, ControlAffineSystem):
            raise TypeError(f"PACBFFilter: system must be a ControlAffineSystem, got {system!r}")
        if not callable(h):
            raise ArgumentTypeError(f"h must be a callable x -> scalar, got {h!r}")
        if not isinstance(bounds, InputBounds) or bounds.size != system.n_controls:
            raise DimensionError(
                f"bounds must be an InputBounds with {system.n_controls} entries, got {bounds!r}"
            )
        if clf is not None and (not isinstance(clf, CLF) or clf.system is not system):
            raise TypeError(f"clf must be a CLF built for the plant system, got {clf!r}")
        self.plant, self.barrier_name, self.clf = system, name, clf
        q = system.n_controls
        self.p_min = _real("p_min", p_min, lo=0.0)
        self.p_max = _real("p_max", p_max, lo=self.p_min, inf_ok=True)
        self.p0 = _real("p0", p0, lo=self.p_min)
        if self.p0 > self.p_max:
            raise ValueError(f"p0 must lie in [p_min, p_max] = [{p_min}, {p_max}], got {p0!r}")
        self.p_gain, self.nu_weight = positive("p_gain", p_gain), positive("nu_weight", nu_weight)
        self.nu_ref, self.p2_ref = _real("nu_ref", nu_ref), _real("p2_ref", p2_ref, lo=0.0)
        self.p2_weight = None if p2_weight is None else positive("p2_weight", p2_weight)
        self.p_rate = None if p_rate is None else positive("p_rate", p_rate)
        self.p_ref = self.p0 if p_ref is None else _real("p_ref", p_ref, lo=self.p_min)
        self.p_slack_weight = (
            None if p_slack_weight is None else positive("p_slack_weight", p_slack_weight)
        )
        expr = to_sx(h(system.x), "h(x)")
        if expr.shape != (1, 1):
            raise DimensionError(f"h(x) must be a scalar, got shape {expr.shape}")
        self.relative_degree = m = _relative_degree(system, expr)
        if m < 2:
            raise RelativeDegreeError(f"PACBFFilter needs h of relative degree >= 2, got {m}")
        alphas = [Linear(1.0)] * m if alphas is None else list(alphas)
        if len(alphas) != m:
            raise RelativeDegreeError(f"h has relative degree {m}; got {len(alphas)} alphas")
        self.alphas = tuple(check_class_k(a, f"alphas[{i}]") for i, a in enumerate(alphas))
        lo, hi = (_real(f"nu_bounds[{i}]", v, inf_ok=True) for i, v in enumerate(nu_bounds))
        if not lo < hi:
            raise ValueError(
                f"nu_bounds must be (lower, upper) with lower < upper, got {nu_bounds}"
            )
        self.nu_bounds = (lo, hi)
        W = np.zeros((q + 1, q + 1))
        W[:q, :q], W[q, q] = checked_weight(weight, q), self.nu_weight
        box = augmented_box(bounds, lo, hi)
        aug = augmented_system(system, 1, f"{system.name}+p")
        super().__init__(aug, box, W, solver, on_infeasible, compile, "pacbf_qp")
        # the disturbance is the plant's (checked against it), not the augmented system's
        self.robustness = Robustness.checked(system, disturbance, None, None)
        self.disturbance = disturbance
        self._terms = self._chain(ca.Function("pacbf_h", [system.x], [expr]))
        self._freeze()

    def _chain(self, h: ca.Function) -> ca.Function:
        """(x_a, w) -> (a (1, q + 1), drift, alpha_m, psi (m,), v): the (robust) PACBF
        chain in the augmented state; v the row's d-coefficient for an unmatched d
        (grad_x psi_{m-1}), else a's plant columns."""
        aug, n, q, m = self.system, self.plant.n_states, self.plant.n_controls, self.relative_degree
        xa, dist = aug.x, self.disturbance
        unmatched = dist is not None and not dist.matched
        w = ca.SX.sym("w", self.robustness.n_w)
        x, g = xa[:n], aug.g_expr[:n, :q]  # d acts on the plant's part only
        psi = [h(x)]
        for i in range(1, m):
            gain = xa[n] if i == m - 1 else 1.0
            level = aug.lie_f(psi[-1])
            if unmatched:
                level = level + worst_rate(dist, psi[-1], x, g, w)
            psi.append(level + gain * self.alphas[i - 1](psi[-1]))
            if unmatched and i < m - 1 and not is_structurally_zero(aug.lie_g(psi[-1])):
                raise RelativeDegreeError(
                    f"PACBFFilter: under an unmatched disturbance the robust chain's psi_{i} "
                    "depends on the inputs (its margin |grad psi| . bound does); use a matched "
                    "disturbance or a barrier whose gradient norm does not reach the inputs"
                )
        last = psi[-1]
        a = aug.lie_g(last)
        v = ca.jacobian(last, x) if unmatched else a[:, :q]
        outs = [a, aug.lie_f(last), self.alphas[m - 1](last), ca.vertcat(*psi), v]
        return ca.Function("pacbf_terms", [xa, w], outs)

    def initial_state(self, x0: Any) -> np.ndarray:
        """(x0, p0): the augmented system's initial state."""
        return np.append(np.asarray(x0, dtype=float).reshape(-1), self.p0)

    def nominal(self, controller: Any) -> GainStateController:
        """``controller`` (written for the plant) as a controller of ``flt.system``."""
        return GainStateController(controller, self.plant.n_states, [self.nu_ref])

    def with_bounds(self, bounds: InputBounds) -> SafetyFilter:
        """This filter on another box: the plant's (q) box (nu keeps ``nu_bounds``) or the
        augmented (q + 1) one."""
        if isinstance(bounds, InputBounds) and bounds.size == self.plant.n_controls:
            bounds = augmented_box(bounds, *self.nu_bounds)
        return super().with_bounds(bounds)

    def add_terms(self, builder: QPBuilder) -> None:
        n, q = self.plant.n_states, self.plant.n_controls
        w = disturbance_inputs(builder, self.robustness)
        a, drift, alpha_m, psi_v, v = self._terms(builder.sym.x, w)
        p1 = builder.sym.x[n]
        c = -drift - self.p2_ref * alpha_m
        _, c = robust_row(self.disturbance, a[:, :q], c, w, v)
        if self.p2_weight is None:
            builder.add_row(a, c, f"pacbf:{self.barrier_name}")
        else:
            # p_2 = p2_ref + e / sqrt(p2_weight) with e of unit weight: the same QP, its
            # Hessian free of the weight's scale (DAQP failed on 2e12 next to 2)
            r = float(np.sqrt(self.p2_weight))
            j = builder.add_variables(1, -r * self.p2_ref, ca.inf, 1.0, 0.0)
            builder.add_row(a, c, f"pacbf:{self.barrier_name}", w={j: alpha_m / r})
            builder.post("p2", "float", lambda z: self.p2_ref + z[q + 1 + j] / r, scalar=True)
        e_nu = ca.DM.zeros(1, q + 1)
        e_nu[q] = 1.0
        builder.add_row(e_nu, -self.p_gain * (p1 - self.p_min), "pacbf:p_min")
        if np.isfinite(self.p_max):
            builder.add_row(-e_nu, -self.p_gain * (self.p_max - p1), "pacbf:p_max")
        if self.p_rate is not None:
            err = p1 - self.p_ref
            slack = {}
            if self.p_slack_weight is not None:
                k = builder.add_variables(1, 0.0, ca.inf, 1.0, 0.0)  # delta_p sqrt(weight)
                slack = {k: 1.0 / float(np.sqrt(self.p_slack_weight))}
            builder.add_row(-2 * err * e_nu, self.p_rate * err**2, "pacbf:p_clf", w=slack)
        if self.clf is not None:
            V, LfV, LgV = self.clf._terms(builder.sym.x[:n])
            c = builder.add_variables(1, 0.0, ca.inf, self.clf.slack_weight, 0.0)
            row = ca.horzcat(-ca.reshape(LgV, 1, q), ca.SX.zeros(1, 1))
            builder.add_row(row, LfV + self.clf.alpha(V), f"clf:{self.clf.name}", w={c: 1.0})
            builder.diag.add("V", V, scalar=True)
        builder.per_barrier("b", psi_v[0], masked=False)
        builder.diag.add("psi", psi_v)
        builder.diag.add("p1", p1, scalar=True)
        builder.post("nu", "float", lambda z: z[q], scalar=True)

    def __repr__(self) -> str:
        return (
            f"PACBFFilter({self.barrier_name!r}, m={self.relative_degree}, p0={self.p0:g}, "
            f"p_range=[{self.p_min:g}, {self.p_max:g}], solver={self.solver!r}"
            f"{robust_repr(self)})"
        )


def _relative_degree(system: ControlAffineSystem, expr: ca.SX) -> int:
    for k in range(1, system.n_states + 1):
        if not is_structurally_zero(system.lie_g(expr)):
            return k
        expr = system.lie_f(expr)
    raise RelativeDegreeError("the input never appears in the first n time derivatives of h")


def _real(name: str, value: Any, lo: float = -np.inf, inf_ok: bool = False) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise TypeError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if np.isnan(v) or (not inf_ok and not np.isfinite(v)) or v < lo:
        what = "a number" if inf_ok else "a finite number"
        raise ValueError(f"{name} must be {what} >= {lo:g}, got {value!r}")
    return v
