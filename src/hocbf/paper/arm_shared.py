"""The arm family's filters on runtime parameters: one filter per method serves every rollout.

Baking each rollout's obstacle into its barrier as constants meant a new filter, a new
compiled loop and a new measurement graph per rollout, so studies ran in CasADi's VM.
Here obstacle i's barrier is one :class:`~hocbf.HOCBF` ``b_i(x, p_i)`` with
``p_i = (x_c, y_c, r, alpha_e)`` [m, m, m, J/m^2] (the energy barrier of the QP (55)
methods shares it and reads its weight from ``p_i[3]``), built once per process together
with each method's filter. A rollout gets that filter on its own input box
(:meth:`hocbf.SafetyFilter.with_bounds`: the same step, so :func:`hocbf.rollout` reuses one
compiled loop per method), its own k_F0 (a live setting) and its parameters in
``params``. The class-K gains k1, k2 and the obstacle count are part of the filter's
graph: rollouts that differ in them get another filter (built once per process too).

Only one obstacle is served this way: with two, ``proposed`` is a Type-2 combinator whose
settings belong to its sub-filters, which cannot be rebuilt on another box
(``with_bounds``); such scenarios keep a filter per rollout (see ``build_arm``).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.barrier import HOCBF
from hocbf.core.class_k import Linear
from hocbf.models import PlanarArm3
from hocbf.paper.scenarios import arm

# p_i of obstacle i: centre x, centre y, radius [m], energy-barrier weight alpha_e [J/m^2]
OBSTACLE_PARAMS = ("x", "y", "radius", "alpha_e")
ALPHA_E = OBSTACLE_PARAMS.index("alpha_e")
# filter graphs (k1, k2) kept per process; a study usually has one
MAX_SHARED = 4


def obstacle_barrier(model: PlanarArm3, name: str, k1: float, k2: float) -> HOCBF:
    """b(x, p) = (x_e(q) - p_0)^2 + (y_e(q) - p_1)^2 - p_2^2 [m^2], eq. (56) with the obstacle
    as parameters (p_3, alpha_e, is read by the energy barrier only); alpha_i = k_i s."""

    def h(x: ca.SX, p: ca.SX) -> ca.SX:
        e = model.end_effector(x[:3])
        return (e[0] - p[0]) ** 2 + (e[1] - p[1]) ** 2 - p[2] ** 2

    return HOCBF(
        model.system, h, [Linear(k1), Linear(k2)], name=name, n_params=len(OBSTACLE_PARAMS)
    )


def energy_weight(p: ca.SX) -> ca.SX:
    """alpha_e of b_D = -1/2 qd' M qd + alpha_e b (eq. 49), read from the parameters."""
    return p[ALPHA_E]


class _Shared:
    """What the rollouts of one (k1, k2) share in a process: the arm, the barrier, and a
    filter per method (built on the first rollout's box, later used on each one's box)."""

    def __init__(self, k1: float, k2: float) -> None:
        self.arm = PlanarArm3()
        self.barrier = obstacle_barrier(self.arm, "obstacle1", k1, k2)
        self.filters: dict[str, Any] = {}


_SHARED: OrderedDict[tuple[float, float], _Shared] = OrderedDict()


def shared(k1: float, k2: float) -> _Shared:
    """The process's shared objects for gains (k1, k2) (built on first use)."""
    key = (float(k1), float(k2))
    if key in _SHARED:
        _SHARED.move_to_end(key)
    else:
        _SHARED[key] = _Shared(*key)
        if len(_SHARED) > MAX_SHARED:
            _SHARED.popitem(last=False)
    return _SHARED[key]


@dataclass(frozen=True)
class SharedArmScenario(arm.ArmScenario):
    """The one-obstacle arm scenario whose filters are the process's shared ones.

    Offers what a study Setup does, plus ``params`` (the filters' runtime parameters,
    which simulate/rollout receive) and ``rollout_compile`` ("auto": the loop is compiled
    once per method and process, so C pays)."""

    rollout_compile = "auto"

    def __post_init__(self) -> None:
        if len(self.barriers) != 1:
            raise ValueError(f"SharedArmScenario serves one obstacle, got {len(self.barriers)}")

    @cached_property
    def _shared(self) -> _Shared:
        p = self.barriers[0]
        return shared(p.k1, p.k2)

    @property
    def arm(self) -> PlanarArm3:  # type: ignore[override]
        return self._shared.arm

    @property
    def system(self):
        return self.arm.system

    @property
    def position_barriers(self) -> tuple[HOCBF, ...]:  # type: ignore[override]
        return (self._shared.barrier,)

    @property
    def params(self) -> dict[str, np.ndarray]:
        """Barrier name -> p = (x_c, y_c, r, alpha_e) of this rollout's obstacle."""
        p = self.barriers[0]
        vector = np.array([*p.obstacle.center, p.obstacle.radius, p.alpha_e], dtype=float)
        return {self._shared.barrier.name: vector}

    def energy_weight(self, index: int):
        return energy_weight

    def safety_filter(self, method: str):
        """The shared filter of ``method`` on this rollout's box and k_F0 (None unfiltered)."""
        filters = self._shared.filters
        if method not in filters:
            filters[method] = super().safety_filter(method)
        proto = filters[method]
        if proto is None:
            return None
        flt = proto.with_bounds(self.bounds())
        if "k_F0" in type(flt)._live:
            flt.k_F0 = self.barriers[0].k_F0
        return flt
