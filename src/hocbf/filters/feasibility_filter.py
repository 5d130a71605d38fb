"""The feasibility-guaranteed safety filter: paper QP (20) with the k_F update (22)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.barrier import HOCBF
from hocbf.core.bounds import InputBounds
from hocbf.core.class_k import Linear, Power, check_class_k
from hocbf.core.compiled import CompileMode
from hocbf.core.disturbance import Disturbance
from hocbf.core.energy_barrier import EnergyBarrier
from hocbf.core.feasibility import FeasibilityConstraint, FeasibilityForm
from hocbf.core.issf import ISSf
from hocbf.core.options import parse_option
from hocbf.core.robust_row import RobustBarrier, Robustness
from hocbf.core.sampled_data import SampledData
from hocbf.core.symbolic import as_vector
from hocbf.core.system import ControlAffineSystem, function_name
from hocbf.errors import BoundsError
from hocbf.filters.adaptive_gain import K_F_RULES, adaptive_k_F_expr
from hocbf.filters.base import SafetyFilter, checked_flag, nonnegative, robust_repr
from hocbf.filters.exact_gain import exact_k_F_expr, smallest_feasible_k_expr
from hocbf.filters.remark2 import remark2_fired, remark2_search
from hocbf.filters.result import OnInfeasible
from hocbf.filters.robust_rows import check_block_name, disturbance_inputs
from hocbf.filters.step import QPBuilder
from hocbf.filters.tie_choice import B_F_TIES, best_tied_branch, switch_function

FIXED, NOT_APPLICABLE = K_F_RULES.index("fixed"), K_F_RULES.index("theorem1_not_applicable")
EXACT, NO_K = K_F_RULES.index("exact"), K_F_RULES.index("no_feasible_k")
K_F_METHODS = ("paper", "exact")
# Several barriers: which feasibility rows the QP holds ("nearest": the smallest b's only).
FEASIBILITY_ROWS = ("all", "nearest")


def _checked_cap(cap: Any) -> tuple[float, float] | None:
    """None or (dt > 0 [s], 0 < c < 1)."""
    if cap is None:
        return None
    try:
        dt, frac = (float(v) for v in cap)
    except (TypeError, ValueError):
        raise ValueError(f"k_F_cap must be None or (dt, c), got {cap!r}") from None
    if not (0 < dt < np.inf and 0 < frac < 1):
        raise ValueError(f"k_F_cap needs dt > 0 [s] and 0 < c < 1, got {cap!r}")
    return dt, frac


class FeasibilityGuaranteedFilter(SafetyFilter):
    """min 1/2 (u - u_nom)' W (u - u_nom)  s.t.  per barrier its HOCBF row and
    L_f b_F + L_g b_F u + k_F alpha_F(b_F) >= 0,  u in U.

    k_F is set at every step by Theorem 1 (QP 22, closed form, k_F >= 0). When
    b_F <= ``b_F_tol`` Theorem 1 does not apply and Remark 2 scales the class-K terms of
    the barrier b_F is derived from (eqs. 30-31) until b_F > b_F_tol; ``info["remark2"]``
    records it. If no scaling restores b_F > 0, k_F = k_F0 is used and
    ``info["k_F_rule"] = "theorem1_not_applicable"``. With ``adapt_k_F=False`` (an
    ablation baseline) k_F = k_F0 at every step and ``info["k_F_rule"] = "fixed"``.

    Several barriers: each has its own HOCBF row, feasibility row, k_F and Remark 2.
    Theorem 1 covers one barrier: with several, the rows of different barriers can still
    conflict with each other and the box (the infeasibility rate is measured, not assumed).

    Args:
        system: the controlled system.
        barrier: a :class:`HOCBF` (b_F derived from it by eq. 18), an
            :class:`EnergyBarrier` (HOCBF row of its position barrier, b_F from b_D: the
            paper's QP 55), or a sequence of them.
        bounds: the input box; must be finite (b_F measures what the box can do).
        k_F0: reference gain k_F0 >= 0 of QP (22); a live setting (``flt.k_F0 = ...``
            takes effect at the next step on every path).
        alpha_F: class-K function of the feasibility row (eq. 19); Linear(1) by default.
        solver, on_infeasible, compile, weight: see :class:`~hocbf.filters.base.SafetyFilter`.
        b_F_tol: Remark 2 fires when b_F <= b_F_tol (units of b_F), finite.
        form: feasibility form for a plain HOCBF (an EnergyBarrier carries its own).
        adapt_k_F: True (default) sets k_F by Theorem 1; False keeps k_F = k_F0.
        k_F_method: ``"paper"`` (default): QP (22). ``"exact"``: the smallest k >= k_F0
            making QP (20) feasible at the current state (closed form,
            :mod:`hocbf.filters.exact_gain`); ``k_F_rule`` reads ``"exact"`` when it is
            above k_F0, ``"no_feasible_k"`` when the HOCBF row misses the box. With
            several barriers each k is the least for its own two rows and the box.
        k_F_cap: None, or (dt [s], c) with 0 < c < 1: k_F <= c / dt, so that the sampled
            feasibility row lets b_F fall by at most a fraction c per step
            (b_F+ >= (1 - k_F dt) b_F to first order). ``info["k_F_capped"]`` says the cap
            cut k_F, ``info["cap_gave_up"]`` that some k makes QP (20) feasible but only
            above the cap (the current-step guarantee is given up; not set where no k
            exists at all).
        smooth_eps: for plain HOCBF barriers, None (eq. 18) or eps > 0: the smooth
            under-approximation of the box term (:mod:`hocbf.core.smooth_box`); an
            EnergyBarrier carries its own.
        disturbance, issf, sampled_data: the robust terms (docs/robustness.md). The HOCBF
            row becomes the robust row; b_F is built from it (the box's reach minus the
            margins: b_F >= 0 iff the robust row meets the box); for an EnergyBarrier
            whose b_F comes from b_D, b_D's row carries the disturbance margin only. The
            feasibility row is itself robust to d: its drift L_f b_F + d_t b_F gets the
            worst case of d's part of d/dt b_F (matched: -|L_g b_F| . bound). So Theorem 1
            holds for the robust QP: it is QP (20) with the robust rows' data, k_F from QP
            (22) on that data keeps the robust rows and the box compatible, and under every
            admissible d the feasibility row keeps b_F >= 0 and the robust HOCBF row keeps
            b >= 0 (both forward invariant in continuous time).
        feasibility_rows: with several barriers, ``"all"`` (default: every barrier's
            feasibility row) or ``"nearest"``: only the barrier(s) with the smallest b at
            the step keep theirs (every HOCBF row stays): a priority order against the
            conflict of one barrier's feasibility row with another's HOCBF row
            (docs/findings.md); ``info["feasibility_row"]`` says whose row was held.
        b_F_ties: ``"upper"`` (default): a tied input of b_F's box term takes u_max
            (:mod:`hocbf.core.ties`). ``"best"``: among the tied branches (same b_F), the
            one whose feasibility row QP (20) can meet with the least k_F
            (:mod:`hocbf.filters.tie_choice`); ``info["tie_switched"]`` is the bit mask of
            the inputs switched to u_min. Not with ``smooth_eps`` (no branches).

    ``info`` per step: ``b`` (N,), ``psi`` (the row barriers' chains, concatenated),
    ``b_F``, ``k_F``, ``k_F_rule``, ``remark2`` (scalars for one barrier, else (N,)),
    ``delta`` (the source barriers' scalings, concatenated), ``weakened`` (Remark 2 scaled
    an inner alpha below 1: the barrier may fall faster than its nominal class-K bound),
    with a cap ``k_F_capped`` and ``cap_gave_up``, and the common entries
    (docs/diagnostics.md).
    """

    _live = ("k_F0",)

    def __init__(
        self,
        system: ControlAffineSystem,
        barrier: HOCBF | EnergyBarrier | Sequence[HOCBF | EnergyBarrier],
        bounds: InputBounds,
        k_F0: float = 1.0,
        alpha_F: Linear | Power | None = None,
        solver: str = "daqp",
        on_infeasible: OnInfeasible | str = OnInfeasible.FALLBACK,
        b_F_tol: float = 1e-9,
        form: FeasibilityForm | str = FeasibilityForm.EQ18,
        adapt_k_F: bool = True,
        compile: CompileMode | str = "auto",
        weight: Any = None,
        k_F_method: str = "paper",
        k_F_cap: tuple[float, float] | None = None,
        smooth_eps: float | None = None,
        feasibility_rows: str = "all",
        b_F_ties: str = "upper",
        *,
        disturbance: Disturbance | None = None,
        issf: ISSf | None = None,
        sampled_data: SampledData | None = None,
    ) -> None:
        super().__init__(
            system, bounds, weight, solver, on_infeasible, compile, "feasibility_qp",
            disturbance, issf, sampled_data,
        )  # fmt: skip
        if not bounds.is_finite:
            raise BoundsError("FeasibilityGuaranteedFilter needs finite input bounds")
        form = parse_option(FeasibilityForm, form, "form")
        many = isinstance(barrier, (list, tuple))
        given = tuple(barrier) if many else (barrier,)
        if not given:
            raise ValueError("FeasibilityGuaranteedFilter needs at least one barrier")
        parts = []
        for bar in given:
            if isinstance(bar, EnergyBarrier):
                row, feas = bar.barrier, bar.feasibility
            elif isinstance(bar, HOCBF):
                row, feas = bar, FeasibilityConstraint(bar, form, smooth_eps)
            else:
                raise TypeError(
                    f"barrier must be a HOCBF or EnergyBarrier, got {type(bar).__name__}"
                )
            if row.system is not system:
                raise ValueError(f"barrier '{row.name}' was built for another system")
            parts.append((row, feas, *_terms_functions(row, feas, self.robustness)))
        check_block_name([p[0] for p in parts], self.robustness)
        self.barrier = barrier
        self.barriers = given
        self._parts = tuple(parts)
        self.row, self.feasibility = parts[0][0], parts[0][1]
        self._k_F0 = nonnegative("k_F0", k_F0)
        self.alpha_F = check_class_k(alpha_F if alpha_F is not None else Linear(1.0), "alpha_F")
        b_F_tol = float(b_F_tol) if isinstance(b_F_tol, (int, float, np.number)) else b_F_tol
        if not isinstance(b_F_tol, float) or not np.isfinite(b_F_tol):
            raise ValueError(f"b_F_tol must be a finite number, got {b_F_tol!r}")
        self.b_F_tol = b_F_tol
        self.adapt_k_F = checked_flag("adapt_k_F", adapt_k_F)
        if k_F_method not in K_F_METHODS:
            raise ValueError(f"k_F_method must be one of {K_F_METHODS}, got {k_F_method!r}")
        self.k_F_method = k_F_method
        self.k_F_cap = _checked_cap(k_F_cap)
        if feasibility_rows not in FEASIBILITY_ROWS:
            raise ValueError(
                f"feasibility_rows must be one of {FEASIBILITY_ROWS}, got {feasibility_rows!r}"
            )
        self.feasibility_rows = feasibility_rows
        if b_F_ties not in B_F_TIES:
            raise ValueError(f"b_F_ties must be one of {B_F_TIES}, got {b_F_ties!r}")
        self.b_F_ties = b_F_ties
        if b_F_ties == "best" and not self.robustness.empty:
            # the tied branches' switch terms are built from the nominal row, not the robust one
            raise ValueError(
                "b_F_ties='best' is not available with disturbance, issf or sampled_data"
            )
        self._switches = (
            tuple(switch_function(row.name, feas) for row, feas, *_ in parts)
            if b_F_ties == "best"
            else None
        )
        self._freeze()

    @property
    def k_F0(self) -> float:
        """Reference gain of QP (22) (live: assigning it changes every execution path)."""
        return self._k_F0

    @k_F0.setter
    def k_F0(self, value: float) -> None:
        value = nonnegative("k_F0", value)
        object.__setattr__(self, "_k_F0", value)
        self._set_live("k_F0", value)

    def b_F(
        self, t: float, x: Any, delta: Any = None, params: Any = None, disturbance: Any = None
    ) -> float:
        """b_F of the first barrier at time t [s], state x (n,), Remark 2 scalings delta
        (the robust b_F with a disturbance; ``disturbance``: [d_hat, e_bound] (2m,) when it
        is estimated)."""
        row, feas, _, b_F_fn, _ = self._parts[0]
        m = feas.source.relative_degree
        d = np.ones(m) if delta is None else as_vector(delta, m, "delta")
        p = np.zeros(0) if params is None else as_vector(params, row.n_params, "params")
        w = self._disturbance_values(disturbance)
        lo, hi = self.bounds.at(t)
        return float(b_F_fn(t, as_vector(x, self.system.n_states, "x"), p, d, w, lo, hi))

    def _disturbance_values(self, given: Any) -> np.ndarray:
        dist, n_w = self.disturbance, self.robustness.n_w
        if dist is None or not dist.estimated:
            if given is not None:
                raise ValueError("disturbance values are only read for an estimated disturbance")
            return np.zeros(0) if dist is None else np.asarray(dist.values()).reshape(-1)
        if given is None:
            raise ValueError(f"the disturbance is estimated: pass disturbance=[d_hat, e] ({n_w},)")
        return as_vector(given, n_w, "disturbance")

    def _held_masks(self, builder: QPBuilder) -> list[ca.SX] | None:
        """Per barrier, 1 where its feasibility row is held; None: every row, always."""
        if self.feasibility_rows == "all" or len(self._parts) == 1:
            return None
        bs = [row.value_function(*builder.barrier_args(row)) for row, *_ in self._parts]
        least = bs[0]
        for b in bs[1:]:
            least = ca.fmin(least, b)
        return [b <= least for b in bs]

    def add_terms(self, builder: QPBuilder) -> None:
        w = disturbance_inputs(builder, self.robustness)
        held = self._held_masks(builder)
        for index, part in enumerate(self._parts):
            if held is None:
                with builder.outlined(f"barrier_{part[0].name}"):
                    self._add_barrier(builder, w, index, *part, None)
            else:  # the held mask compares every barrier's b: stated inline
                self._add_barrier(builder, w, index, *part, held[index])

    def _add_barrier(
        self,
        builder: QPBuilder,
        w: Any,
        index: int,
        row: HOCBF,
        feas: FeasibilityConstraint,
        terms: ca.Function,
        b_F_fn: ca.Function,
        psi_fn: ca.Function,
        keep: Any,
    ) -> None:
        """One barrier's HOCBF row, feasibility row (k_F by Theorem 1) and diagnostics;
        ``keep``: None, or where its feasibility row is held (``feasibility_rows``)."""
        sym = builder.sym
        source = feas.source
        t, x, p = builder.barrier_args(row)
        k_F0 = builder.setting(f"k_F0/{row.name}", self._k_F0, owner=self)
        delta, (a, c, b_F, drift, Lg_b_F, psi, b), fired = self._remark2(
            builder, row.name, source, (t, x, p, w), terms, b_F_fn, psi_fn
        )
        if self._switches is not None:
            tied, d_drift, d_Lg = self._switches[index](t, x, p, delta, *sym.box)
            drift, Lg_b_F, switched = best_tied_branch(
                drift, Lg_b_F, tied, d_drift, d_Lg, a, c, sym.lower, sym.upper
            )
            builder.per_barrier("tie_switched", switched, scalar_if_one=True)
        alpha = self.alpha_F(b_F)
        applies = ca.logic_and(b_F > 0, alpha > 0)
        if self.adapt_k_F and self.k_F_method == "exact":
            k, binds, exists = exact_k_F_expr(
                k_F0, alpha, drift, Lg_b_F, a, c, sym.lower, sym.upper
            )
            rule = ca.if_else(exists, ca.if_else(binds, float(EXACT), 0.0), float(NO_K))
        elif self.adapt_k_F:
            k, rule, _ = adaptive_k_F_expr(k_F0, alpha, drift, Lg_b_F, a, -c, sym.lower, sym.upper)
        if self.adapt_k_F:
            k_F = ca.if_else(applies, k, k_F0)
            rule = ca.if_else(applies, rule, float(NOT_APPLICABLE))
        else:
            k_F, rule = k_F0, ca.SX(float(FIXED))
        if self.k_F_cap is not None:
            dt_cap, frac = self.k_F_cap
            k_max = frac / dt_cap
            need = smallest_feasible_k_expr(alpha, drift, Lg_b_F, a, c, *sym.box[:2])
            builder.per_barrier("k_F_capped", k_F > k_max, "bool", scalar_if_one=True)
            # some k makes QP (20) feasible, but only above the cap
            gave_up = ca.logic_and(applies, ca.logic_and(need > k_max, need < ca.inf))
            builder.per_barrier("cap_gave_up", gave_up, "bool", scalar_if_one=True)
            k_F = ca.fmin(k_F, k_max)
        m = source.relative_degree
        weakened = ca.mmin(delta[: m - 1]) < 1 if m > 1 else ca.SX(0.0)
        builder.add_row(a, c, f"hocbf:{row.name}")
        outer = builder.mask
        if keep is not None:  # the row holds only where this barrier is the nearest
            builder.mask = keep if outer is None else ca.logic_and(outer, keep)
        builder.add_row(Lg_b_F, -(drift + k_F * alpha), f"feasibility:{row.name}")
        builder.mask = outer
        if keep is not None:
            builder.per_barrier("feasibility_row", keep, "bool")
        builder.per_barrier("b", b, masked=False)
        builder.per_barrier("psi", psi)
        builder.per_barrier("b_F", b_F, scalar_if_one=True)
        builder.per_barrier("k_F", k_F, scalar_if_one=True)
        builder.per_barrier("k_F_rule", rule, "code", K_F_RULES, scalar_if_one=True)
        builder.per_barrier("remark2", fired, "bool", scalar_if_one=True)
        builder.per_barrier("delta", delta)
        builder.per_barrier("weakened", weakened, "bool", scalar_if_one=True)

    def _remark2(
        self, builder: QPBuilder, name: str, source: HOCBF, head: tuple, terms: ca.Function,
        b_F_fn: ca.Function, psi_fn: ca.Function,
    ) -> tuple[ca.SX, tuple[ca.SX, ...], ca.SX]:  # fmt: skip
        """(delta, the barrier's terms at delta, fired): Remark 2's scalings, ones unless
        b_F <= b_F_tol. The search and the terms at its delta are one lazy term (evaluated
        only where Remark 2 fires); elsewhere the terms at ones, computed anyway for b_F."""
        (t, x, p, w), sym = head, builder.sym
        m = source.relative_degree
        ones = ca.DM.ones(m)
        now = terms(t, x, p, ones, w, *sym.box)
        fired = remark2_fired(now[2], self.b_F_tol)
        delta = remark2_search(
            lambda d: b_F_fn(t, x, p, d, w, sym.lower, sym.upper), source,
            psi_fn(t, x, p, ones, w), self.b_F_tol, b_F_fn(t, x, p, ones, w, *sym.box[:2]),
        )  # fmt: skip
        then = terms(t, x, p, delta, w, *sym.box)
        sizes = [ca.vec(v).numel() for v in now]
        both = builder.lazy(
            f"remark2_{name}", fired, ca.vertcat(delta, *map(ca.vec, then)),
            ca.vertcat(ones, *map(ca.vec, now)),
        )  # fmt: skip
        parts = ca.vertsplit(both, list(np.cumsum([0, m, *sizes])))
        values = tuple(ca.reshape(v, e.shape) for v, e in zip(parts[1:], now, strict=True))
        return parts[0], values, fired

    def __repr__(self) -> str:
        return (
            f"FeasibilityGuaranteedFilter(barrier={self.barrier!r}, k_F0={self.k_F0}, "
            f"alpha_F={self.alpha_F}, form={self.feasibility.form.value}, solver={self.solver!r}, "
            f"adapt_k_F={self.adapt_k_F}{self._extra_repr()})"
        )

    def _extra_repr(self) -> str:
        out = "" if self.k_F_method == "paper" else f", k_F_method={self.k_F_method!r}"
        if self.feasibility_rows != "all":
            out += f", feasibility_rows={self.feasibility_rows!r}"
        if self.b_F_ties != "upper":
            out += f", b_F_ties={self.b_F_ties!r}"
        out += "" if self.k_F_cap is None else f", k_F_cap={self.k_F_cap}"
        return out + robust_repr(self)


def _terms_functions(
    row: HOCBF, feas: FeasibilityConstraint, robust: Robustness
) -> tuple[ca.Function, ca.Function, ca.Function]:
    """(t, x, p, delta, w, box...) -> (a, c, b_F, drift, L_g b_F, psi, b) of one barrier,
    (t, x, p, delta, w, lower, upper) -> b_F for Remark 2's candidates and
    (t, x, p, delta, w) -> the source's chain psi.

    delta scales the source of b_F (the row itself, or b_D for an energy barrier, whose
    row keeps delta = 1); drift = L_f b_F + d_t b_F (+ the worst case of d's part of
    d/dt b_F under a disturbance). w: the disturbance block [d_hat; e] (empty without one).
    Under ``robust`` the row and the source are :class:`RobustBarrier` views, and b_F is
    the feasibility constraint of the robust source row (docs/robustness.md).
    """
    source = feas.source
    w = ca.SX.sym("w", robust.n_w)
    rate_worst = None
    if not robust.empty:
        robust_row = RobustBarrier(row, robust, w)
        source_view = (
            robust_row
            if source is row
            else RobustBarrier(source, robust.disturbance_only(), w, row_terms=False)
        )
        feas = FeasibilityConstraint(source_view, feas.form, feas.smooth_eps)  # type: ignore[arg-type]
        row, source, rate_worst = robust_row, source_view, source_view.rate_worst
    exprs = [row.a_expr, row.c_expr, ca.vertcat(*row.psi_exprs), row.b_expr]
    if source is not row:  # energy barrier: the row in b_D's symbols, its own delta at 1
        exprs = ca.substitute(
            exprs,
            [row.delta, row.t, row.p],
            [ca.DM.ones(row.relative_degree), source.t, source.p],
        )
    a, c, psi, b = exprs
    drift = feas.Lf_b_F_expr + feas.dt_b_F_expr
    if rate_worst is not None:
        drift = drift + rate_worst(feas.b_F_expr)
    head = [source.t, source.system.x, source.p, source.delta, w]
    terms = ca.Function(
        function_name(row.name, "feasibility_terms"),
        [*head, *feas.bound_symbols],
        [a, c, feas.b_F_expr, drift, feas.Lg_b_F_expr, psi, b],
    )
    b_F = ca.Function(
        function_name(row.name, "b_F"), [*head, feas.lower, feas.upper], [feas.b_F_expr]
    )
    psi_source = ca.Function(
        function_name(row.name, "source_psi"), head, [ca.vertcat(*source.psi_exprs)]
    )
    return terms, b_F, psi_source
