"""A planar point mass among disc obstacles under tight input bounds: a second system family.

The plant is the double integrator p'' = u written as an Euler-Lagrange system with
M = I (unit mass [kg], C = 0), state x = [p, v] in R^4 (m, m/s), input u in R^2 [N],
|u_i| <= u_max. Each disc gives b_i(p) = |p - c_i|^2 - r_i^2 [m^2], of relative degree
two. The nominal controller is a saturated PD towards a goal, which drives straight
through whatever lies in between.

Methods (built by the functions in ``_FILTERS``; a new method is one entry there):

- ``proposed``: per obstacle QP (20) with b_F derived from the HOCBF of b_i by eq. (18)
  and k_F from (22), switched by the Type-2 filter (eqs. 36-42).
- ``proposed_energy``: the Euler-Lagrange construction of the arm, the energy barrier
  b_D = -1/2 |v|^2 + alpha_e b_i (eq. 49) with eq. (18) applied to b_D (QP 55), switched
  the same way.
- ``no_feasibility_constraint``: QP (13) holding every obstacle's HOCBF row.
- ``unfiltered``: the PD alone.
- ``slack``, ``optimal_decay``, ``fixed_k_F``: the ablation baselines of docs/baselines.md
  (QP 13 softened, the optimal-decay HOCBF, ``proposed`` without the k_F update).
- ``proposed_exact_k_F``, ``proposed_smooth_b_F``: ``proposed`` with the least feasible
  k_F / the smooth box term; ``proposed_energy_row_b_F``: ``proposed_energy`` with b_F
  from b_i's own row (issue 14, docs/findings.md).

The activation sets are A_i = {0 <= b_i <= a_i(x)} with a_i = activation_gain * 1/2 |v|^2,
the arm's eq. (57) scaled: the filter must switch on while braking is still possible,
which at these bounds is earlier than b_i = 1/2 |v|^2. For ``proposed_energy``,
b_D >= 0 on entering A_i needs activation_gain >= 1 / alpha_e.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.barrier import HOCBF
from hocbf.core.bounds import InputBounds
from hocbf.core.class_k import Linear
from hocbf.core.energy_barrier import EnergyBarrier
from hocbf.core.euler_lagrange import EulerLagrangeSystem
from hocbf.core.feasibility import FeasibilityForm
from hocbf.filters.feasibility_filter import FeasibilityGuaranteedFilter
from hocbf.filters.hocbf_filter import HOCBFFilter
from hocbf.filters.optimal_decay_filter import OptimalDecayFilter
from hocbf.filters.slack_filter import SlackHOCBFFilter
from hocbf.filters.type2_filter import Type2Filter
from hocbf.models.double_integrator import disc_obstacle
from hocbf.paper.scenarios.arm import BarrierParams
from hocbf.paper.scenarios.metrics import measured_run
from hocbf.paper.scenarios.run_result import Obstacle, RunResult
from hocbf.paper.scenarios.runner import hermite_between
from hocbf.sim.simulate import simulate
from hocbf.sim.trajectory import Trajectory


@dataclass(frozen=True)
class GoalPD:
    """u = sat_U(kp (goal - p) - kd v): the nominal controller, state x = [p, v].

    kp [N/m], kd [N s/m]; saturation keeps u_nom inside U, as Theorem 3 assumes.
    """

    goal: tuple[float, float]
    kp: float
    kd: float
    bounds: InputBounds

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        lo, hi = self.bounds.at(t)
        raw = self.kp * (np.asarray(self.goal) - x[:2]) - self.kd * x[2:]
        return np.clip(raw, lo, hi)

    # -- compiled form (hocbf.rollout; protocol hocbf.sim.compiled_step.CompilableController)
    def initial_state(self) -> np.ndarray:
        """No controller state: (0,)."""
        return np.zeros(0)

    def schedule(self, t: np.ndarray) -> np.ndarray:
        """(N, 4): the box [lower, upper] at each step time t (N,), as ``__call__`` reads it."""
        return np.array([np.concatenate(self.bounds.at(float(ti))) for ti in t]).reshape(-1, 4)

    def compiled_step(self, x: ca.SX, z: ca.SX, w: ca.SX, dt: float) -> tuple[ca.SX, ca.SX]:
        """``__call__`` in CasADi ops, the box from the schedule row w; z passes through."""
        raw = self.kp * (ca.DM(self.goal) - x[:2]) - self.kd * x[2:]
        return ca.fmin(ca.fmax(raw, w[:2]), w[2:]), z


@dataclass(frozen=True)
class PointMassScenario:
    """One run: start state, goal, obstacles with their barrier parameters, bound, horizon.

    Attributes:
        name, description: for tables.
        barriers: one :class:`BarrierParams` per disc (centre and radius in m).
        u_max: symmetric bound on each input component [N] (= m/s^2 at unit mass).
        p0, v0: initial position [m] and velocity [m/s]. goal: the PD's target [m].
        kp, kd: PD gains. duration, dt: horizon and step [s].
        activation_gain: a_i = activation_gain * 1/2 |v|^2 of the Type-2 sets [s^2].
        compile: handed to the filters that take it (see :class:`ArmScenario`).
    """

    name: str
    description: str
    barriers: tuple[BarrierParams, ...]
    u_max: float = 1.0
    p0: tuple[float, float] = (0.0, 0.0)
    v0: tuple[float, float] = (1.5, 0.0)
    goal: tuple[float, float] = (6.0, 0.0)
    kp: float = 1.0
    kd: float = 1.0
    duration: float = 6.0
    dt: float = 2e-3
    activation_gain: float = 5.0
    compile: str = "auto"

    def __post_init__(self) -> None:
        if not self.barriers:
            raise ValueError("a point-mass scenario needs at least one obstacle")
        if not (np.isfinite(self.u_max) and self.u_max > 0):
            raise ValueError(f"u_max must be a finite number > 0 [N], got {self.u_max!r}")
        if not (np.isfinite(self.activation_gain) and self.activation_gain > 0):
            raise ValueError(f"activation_gain must be > 0 [s^2], got {self.activation_gain!r}")
        for i, p in enumerate(self.barriers, 1):
            gap = np.hypot(*np.subtract(self.p0, p.obstacle.center)) - p.obstacle.radius
            if gap <= 0:
                raise ValueError(
                    f"the start p0={self.p0} lies inside obstacle {i} (centre "
                    f"{p.obstacle.center}, radius {p.obstacle.radius}): b_{i}(x0) < 0"
                )

    @cached_property
    def system(self) -> EulerLagrangeSystem:
        return EulerLagrangeSystem(lambda q: ca.SX.eye(2), None, 2, name="point_mass")

    @property
    def obstacles(self):
        return tuple(p.obstacle for p in self.barriers)

    @property
    def x0(self) -> np.ndarray:
        return np.array([*self.p0, *self.v0], dtype=float)

    def bounds(self) -> InputBounds:
        return InputBounds([-self.u_max] * 2, [self.u_max] * 2)

    def controller(self) -> GoalPD:
        return GoalPD(self.goal, self.kp, self.kd, self.bounds())

    @cached_property
    def position_barriers(self) -> tuple[HOCBF, ...]:
        """b_i = |p - c_i|^2 - r_i^2 with alpha_1 = k1 s, alpha_2 = k2 s."""
        return tuple(
            HOCBF(
                self.system,
                disc_obstacle(p.obstacle.center, p.obstacle.radius),
                [Linear(p.k1), Linear(p.k2)],
                name=f"obstacle{i + 1}",
            )
            for i, p in enumerate(self.barriers)
        )

    def activation(self, x: np.ndarray) -> float:
        """a_i(x) = activation_gain * 1/2 |v|^2 [m^2], the same for every obstacle.

        A numeric x gives a float; a CasADi SX x gives the expression (compiled rollout).
        """
        speed2 = x[2] ** 2 + x[3] ** 2
        return self.activation_gain * 0.5 * (speed2 if isinstance(speed2, ca.SX) else float(speed2))

    def safety_filter(self, method: str):
        """The filter of ``method`` (None for "unfiltered")."""
        try:
            build = _FILTERS[method]
        except KeyError:
            raise ValueError(f"unknown method {method!r}; valid methods: {list(METHODS)}") from None
        return build(self)


def _type2(scenario: PointMassScenario, filters: list[FeasibilityGuaranteedFilter]):
    if len(filters) == 1:
        return filters[0]
    return Type2Filter(filters, activation=[scenario.activation] * len(filters))


def _proposed(scenario: PointMassScenario, adapt_k_F: bool = True, **options: Any):
    """QP (20) from the HOCBF of each b_i (eq. 18), one per obstacle, Type-2 switched;
    ``options`` go to each FeasibilityGuaranteedFilter (the issue-14 variants)."""
    bounds = scenario.bounds()  # one object shared by the sub-filters (the compiled rollout)
    return _type2(
        scenario,
        [
            FeasibilityGuaranteedFilter(
                scenario.system,
                bar,
                bounds,
                k_F0=p.k_F0,
                alpha_F=Linear(1.0),
                adapt_k_F=adapt_k_F,
                compile=scenario.compile,
                **options,
            )
            for bar, p in zip(scenario.position_barriers, scenario.barriers, strict=True)
        ],
    )


def _proposed_energy(scenario: PointMassScenario, **energy_options: Any):
    """QP (55) per obstacle: b_F of the energy barrier b_D (eq. 49, eq. 18), Type-2 switched."""
    system, bounds = scenario.system, scenario.bounds()
    return _type2(
        scenario,
        [
            FeasibilityGuaranteedFilter(
                system,
                EnergyBarrier(bar, p.alpha_e, Linear(1.0), FeasibilityForm.EQ18, **energy_options),
                bounds,
                k_F0=p.k_F0,
                alpha_F=Linear(1.0),
                compile=scenario.compile,
            )
            for bar, p in zip(scenario.position_barriers, scenario.barriers, strict=True)
        ],
    )


# The smooth box term's eps for b_i's row a = 2 (p - c_i) [m] (core/smooth_box.py).
SMOOTH_EPS = 0.05
_FILTERS: dict[str, Callable[[PointMassScenario], Any]] = {
    "proposed": _proposed,
    "proposed_energy": _proposed_energy,
    "no_feasibility_constraint": lambda s: HOCBFFilter(
        s.system, s.position_barriers, s.bounds(), compile=s.compile
    ),
    "unfiltered": lambda s: None,
    # ablation baselines (docs/baselines.md)
    "slack": lambda s: SlackHOCBFFilter(
        s.system, s.position_barriers, s.bounds(), compile=s.compile
    ),
    "optimal_decay": lambda s: OptimalDecayFilter(
        s.system, s.position_barriers, s.bounds(), compile=s.compile
    ),
    "fixed_k_F": lambda s: _proposed(s, adapt_k_F=False),
    # beyond the paper (issue 14, docs/findings.md)
    "proposed_exact_k_F": lambda s: _proposed(s, k_F_method="exact"),
    "proposed_smooth_b_F": lambda s: _proposed(s, smooth_eps=SMOOTH_EPS),
    "proposed_energy_row_b_F": lambda s: _proposed_energy(s, b_F_from="row"),
}
METHODS = tuple(_FILTERS)
VARIANT_METHODS = ("proposed_exact_k_F", "proposed_smooth_b_F", "proposed_energy_row_b_F")


# k1 = k2 = 3 keep psi_1(x0) >= 0 at the default start; alpha_e = 0.2 = 1 / activation_gain.
EXAMPLE_GAINS = {"k1": 3.0, "k2": 3.0, "alpha_e": 0.2, "k_F0": 1.0}
EXAMPLE = PointMassScenario(
    "three_discs",
    "point mass at 1.5 m/s towards three discs, |u_i| <= 1 N",
    tuple(
        BarrierParams(Obstacle(c, r), **EXAMPLE_GAINS)
        for c, r in (((2.0, 0.1), 0.5), ((3.5, -0.4), 0.4), ((4.5, 0.5), 0.5))
    ),
    v0=(1.5, 0.0),
)


def run_point_mass(scenario: PointMassScenario, method: str) -> RunResult:
    """Simulate ``scenario`` under ``method`` and measure it (b also between samples)."""
    flt = scenario.safety_filter(method)
    traj = simulate(
        scenario.system,
        scenario.controller(),
        flt,
        x0=scenario.x0,
        dt=scenario.dt,
        duration=scenario.duration,
    )
    return measure_point_mass(scenario, method, traj)


def measure_point_mass(scenario: PointMassScenario, method: str, traj: Trajectory) -> RunResult:
    """The metrics of ``traj``, a run of ``scenario`` under ``method`` (from any engine)."""
    p, v = traj.x[:, :2], traj.x[:, 2:]
    goal = np.broadcast_to(np.asarray(scenario.goal, dtype=float), p.shape)
    between = hermite_between(p, v, scenario.dt)
    return measured_run(scenario, method, traj, (p, between), (goal, goal))
