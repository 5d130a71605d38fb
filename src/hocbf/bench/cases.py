"""The named per-step benchmark cases: one line each in :data:`CASES`.

A case is a problem (see :mod:`hocbf.bench.problems`), a filter kind and an
implementation; ``build(problem)`` returns the step ``(t, x, u_nom) -> result``. Every row
is compared with the ``"hocbf"`` row of the same problem and filter (its ratio and the
largest difference of the inputs are reported).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hocbf.bench import reference
from hocbf.bench.problems import Problem
from hocbf.bench.robust import ROWS as ROBUST_ROWS
from hocbf.bench.robust import robust_step
from hocbf.filters.driver import interpret
from hocbf.filters.feasibility_filter import FeasibilityGuaranteedFilter
from hocbf.filters.hocbf_filter import HOCBFFilter
from hocbf.filters.result import FilterResult
from hocbf.filters.type2_filter import Type2Filter
from hocbf.qp import solve_qp

Step = Callable[[float, np.ndarray, np.ndarray], object]

HOCBF_IMPL = "hocbf"
GENERAL_IMPL = "hocbf general path"  # VM terms, a QP object and solve_qp: the path before


@dataclass(frozen=True)
class Case:
    """One row of the table.

    Attributes:
        problem: key of :data:`PROBLEMS` (``"di1"``, ``"di2"``, ``"arm1"``, ``"arm2"``).
        filter: ``"plain"``, ``"feasibility"``, ``"type2"`` or a baseline's name.
        implementation: ``"hocbf"``, ``"hocbf general path"``, ``"cvxpy"``, ...
        build: problem -> step function.
        requires: modules that must import, else the row is skipped with a note.
        compare_to: the filter whose ``"hocbf"`` row this one is compared with (default:
            its own filter).
    """

    problem: str
    filter: str
    implementation: str
    build: Callable[[Problem], Step]
    requires: tuple[str, ...] = ()
    compare_to: str | None = None

    @property
    def name(self) -> str:
        return f"{self.problem} / {self.filter} / {self.implementation}"

    @property
    def key(self) -> tuple[str, str]:
        return (self.problem, self.filter)

    @property
    def reference_key(self) -> tuple[str, str]:
        return (self.problem, self.compare_to or self.filter)


PROBLEMS = {"di1": ("di", 1), "di2": ("di", 2), "arm1": ("arm", 1), "arm2": ("arm", 2)}


def plain(p: Problem) -> HOCBFFilter:
    return HOCBFFilter(p.system, p.barriers, p.bounds)


def feasibility(p: Problem, i: int = 0) -> FeasibilityGuaranteedFilter:
    return FeasibilityGuaranteedFilter(
        p.system, p.feasibility_barriers()[i], p.bounds, k_F0=p.k_F0(i)
    )


def fixed_gain(p: Problem) -> FeasibilityGuaranteedFilter:
    """QP (20) with k_F = k_F0 throughout (the ``fixed_k_F`` ablation)."""
    return FeasibilityGuaranteedFilter(
        p.system, p.feasibility_barriers()[0], p.bounds, k_F0=p.k_F0(0), adapt_k_F=False
    )


def type2(p: Problem) -> Type2Filter:
    """QP (60) on the arm (a_i = kinetic energy, eq. 57); a_i = 0.5 on the double integrator."""
    filters = [feasibility(p, i) for i in range(p.n_obstacles)]
    edge = p.arm.kinetic_energy if p.kind == "arm" else 0.5
    return Type2Filter(filters, activation=[edge] * len(filters))


def general(make: Callable[[Problem], Any]) -> Callable[[Problem], Step]:
    """The general path of ``make``'s filter: a QP object per step, solved by solve_qp."""

    def build(p: Problem) -> Step:
        flt = make(p)

        def run(t: float, x: np.ndarray, u_nom: np.ndarray):
            qp = flt.build_qp(t, x, u_nom)
            return FilterResult(*interpret(qp, solve_qp(qp, "daqp"), flt.on_infeasible, {}), {})

        return run

    return build


def _rows(p: Problem, kind: str) -> reference.Rows:
    if p.kind == "di" and kind == "plain":
        return reference.di_plain_rows
    if kind == "plain":
        return reference.casadi_plain_rows(p)
    return reference.casadi_fg_rows(feasibility(p))


def with_quadprog(kind: str) -> Callable[[Problem], Step]:
    def build(p: Problem) -> Step:
        lo, hi = p.bounds.at(0.0)
        return reference.step(_rows(p, kind), reference.quadprog_solver(lo, hi))

    return build


def with_cvxpy(kind: str) -> Callable[[Problem], Step]:
    def build(p: Problem) -> Step:
        lo, hi = p.bounds.at(0.0)
        k = p.n_obstacles if kind == "plain" else 2
        return reference.step(_rows(p, kind), reference.cvxpy_solver(lo, hi, k))

    return build


# ---- BASELINE FILTERS: the single place to wire the comparison filters in --------------
# name -> (module, class). Built as cls(system, barriers, bounds); a missing module or a
# different constructor skips the row with a note.
BASELINES = {
    "slack": ("hocbf.filters.slack_filter", "SlackHOCBFFilter"),
    "optimal_decay": ("hocbf.filters.optimal_decay_filter", "OptimalDecayFilter"),
}


def baseline(name: str) -> Callable[[Problem], Step]:
    module, cls = BASELINES[name]

    def build(p: Problem) -> Step:
        flt = getattr(importlib.import_module(module), cls)(p.system, p.barriers, p.bounds)
        return flt.solve

    return build


def raw_daqp(p: Problem) -> Step:
    """``daqp.solve`` alone on the feasibility filter's QP of each sample (built beforehand):
    the solver call the filter step is compared with (issue 10: at most 1.5x)."""
    import daqp

    flt = feasibility(p)
    data = {}
    for t, x, u_nom in p.samples:
        qp = flt.build_qp(t, x, u_nom)
        k = qp.A.shape[0]
        data[id(x)] = (qp.H, qp.q, np.ascontiguousarray(qp.A), np.concatenate([qp.upper,
                       np.full(k, np.inf)]), np.concatenate([qp.lower, qp.c]),
                       np.zeros(qp.n + k, dtype=np.intc))  # fmt: skip

    def run(t: float, x: np.ndarray, u_nom: np.ndarray):
        z, _, flag, _ = daqp.solve(*data[id(x)])
        return z if flag > 0 else None

    return run


def _hocbf(make: Callable[[Problem], object]) -> Callable[[Problem], Step]:
    return lambda p: make(p).solve  # type: ignore[attr-defined]


CASES: list[Case] = [
    # hocbf's own filters (the rows everything is compared with)
    Case("di1", "plain", HOCBF_IMPL, _hocbf(plain)),
    Case("di1", "feasibility", HOCBF_IMPL, _hocbf(feasibility)),
    Case("di1", "type2", HOCBF_IMPL, _hocbf(type2)),
    Case("di2", "plain", HOCBF_IMPL, _hocbf(plain)),
    Case("di2", "type2", HOCBF_IMPL, _hocbf(type2)),
    Case("arm1", "plain", HOCBF_IMPL, _hocbf(plain)),
    Case("arm1", "feasibility", HOCBF_IMPL, _hocbf(feasibility)),
    Case("arm2", "plain", HOCBF_IMPL, _hocbf(plain)),
    Case("arm2", "type2", HOCBF_IMPL, _hocbf(type2)),
    # the solver call alone, on the same QPs
    Case("arm1", "feasibility", "daqp.solve only", raw_daqp),
    # the general path (what every step cost before the compiled path)
    Case("di1", "plain", GENERAL_IMPL, general(plain)),
    Case("di1", "feasibility", GENERAL_IMPL, general(feasibility)),
    Case("arm1", "feasibility", GENERAL_IMPL, general(feasibility)),
    # reference implementations of the same QPs
    Case("di1", "plain", "numpy + quadprog", with_quadprog("plain"), ("quadprog",)),
    Case("di1", "plain", "cvxpy", with_cvxpy("plain"), ("cvxpy",)),
    Case("di1", "feasibility", "numpy + quadprog", with_quadprog("fg"), ("quadprog",)),
    Case("di1", "feasibility", "cvxpy", with_cvxpy("fg"), ("cvxpy",)),
    Case("arm1", "plain", "numpy + quadprog", with_quadprog("plain"), ("quadprog",)),
    Case("arm1", "plain", "cvxpy", with_cvxpy("plain"), ("cvxpy",)),
    Case("arm1", "feasibility", "numpy + quadprog", with_quadprog("fg"), ("quadprog",)),
    Case("arm1", "feasibility", "cvxpy", with_cvxpy("fg"), ("cvxpy",)),
    # baseline filters (other modules; skipped with a note where absent)
    Case("di1", "fixed_k_F", HOCBF_IMPL, _hocbf(fixed_gain), (), "feasibility"),
    Case("arm1", "fixed_k_F", HOCBF_IMPL, _hocbf(fixed_gain), (), "feasibility"),
    *(
        Case(problem, name, HOCBF_IMPL, baseline(name), (BASELINES[name][0],), "feasibility")
        for name in BASELINES
        for problem in ("di1", "arm1")
    ),
    # the robust terms of issue 19, beside the nominal step they extend
    *(
        Case(problem, f"{base}+{kind}", HOCBF_IMPL, robust_step(base, kind), (), base)
        for problem, base, kind in ROBUST_ROWS
    ),
]
