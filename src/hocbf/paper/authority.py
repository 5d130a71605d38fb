"""A benchmark where the input bounds bind: the authority sweep (issue 14, docs/findings.md).

The paper's scenarios leave a 30x margin between what the barrier row asks of the box and
what the box can do, so every method looks alike. Here the bound is set from that demand:

    requirement r = peak over the run of QP (13) (the plain HOCBF filter, under the base
    bound, samples while b >= 0) of max(0, c) / ||a||_1, the least box half-width at which
    the HOCBF row a u >= c has a point in a symmetric box;  u_max = ratio * r.

(The issue's measure: along case 1 r = 0.154 N m against the paper's 5 N m, ratio 32.)

ratio < 1: the box cannot hold the row somewhere along the nominal motion; ratio >> 1:
the paper's regime. Each cell (system, ratio, initial kinetic energy, dt) is run with every
method; the cell records whether Theorem 1's assumptions hold at the start (b_F(x0) > 0 for
the paper's method and x0 in the set its b_F is derived from: b_D >= 0 for the arm's
energy barrier, b >= 0 and psi_1 >= 0 for the point mass's HOCBF).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from hocbf.paper.scenarios.arm import BarrierParams
from hocbf.paper.scenarios.point_mass import PointMassScenario, run_point_mass
from hocbf.paper.scenarios.registry import get_scenario
from hocbf.paper.scenarios.run_result import Obstacle
from hocbf.paper.scenarios.runner import run
from hocbf.paper.stress import energy_barrier_at_start
from hocbf.sim.simulate import simulate

SYSTEMS = ("arm", "point_mass")
ARM_METHODS = (
    "proposed", "proposed_exact_k_F", "proposed_row_b_F", "proposed_smooth_b_F",
    "no_feasibility_constraint", "slack", "optimal_decay", "fixed_k_F",
)  # fmt: skip
POINT_MASS_METHODS = (
    "proposed", "proposed_exact_k_F", "proposed_smooth_b_F", "proposed_energy",
    "proposed_energy_row_b_F", "no_feasibility_constraint", "slack", "optimal_decay",
    "fixed_k_F",
)  # fmt: skip
METHODS = {"arm": ARM_METHODS, "point_mass": POINT_MASS_METHODS}
# default grid: a few minutes on two cores
RATIOS = (0.25, 0.5, 1.0, 2.0, 4.0, 12.0)
KINETIC = {"arm": (0.1, 1.0), "point_mass": (0.5, 2.0)}  # initial kinetic energy [J]
DTS = {"arm": (1e-3, 1e-2), "point_mass": (2e-3, 2e-2)}  # sampling period [s]
DURATION = {"arm": 2.0, "point_mass": 4.0}  # horizon [s]
BASE_U_MAX = {"arm": 5.0, "point_mass": 1.0}  # bound of the requirement run [N m], [N]
REQUIREMENT_METHOD = "no_feasibility_constraint"  # QP (13): its row is what the box must hold


@dataclass(frozen=True)
class Cell:
    system: str
    ratio: float
    kinetic: float  # [J]
    dt: float  # [s]


@dataclass(frozen=True)
class RunRecord:
    """One (cell, method) run; see the module docstring for ``assumptions_hold``."""

    system: str
    method: str
    ratio: float
    kinetic: float
    dt: float
    u_max: float
    requirement: float
    assumptions_hold: bool
    n_steps: int
    infeasible_steps: int
    min_b: float
    max_input_jump: float  # max_k ||u_{k+1} - u_k||_inf
    b_F_zero_crossings: int  # steps where b_F went from > 0 to <= 0
    k_F_max: float
    intervention: float  # mean ||u - u_nom||_2
    step_us: float  # median solve time per step [us]

    @property
    def feasible(self) -> bool:
        return self.infeasible_steps == 0

    @property
    def safe(self) -> bool:
        return self.min_b >= 0.0


def base_scenario(cell: Cell, u_max: float) -> Any:
    """The cell's scenario at bound ``u_max``."""
    if cell.system == "arm":
        sc = get_scenario("stress_moving_start")  # case 1's obstacle, 3 s reference
        M11 = float(sc.arm.mass(np.array([0.05, 0.0, 0.0]))[0, 0])
        speed = math.sqrt(2.0 * cell.kinetic / M11)  # joint 1 towards the obstacle
        return dataclasses.replace(
            sc, qd0=(speed, 0.0, 0.0), u_max=u_max, dt=cell.dt,
            duration=DURATION["arm"], compile="vm",
        )  # fmt: skip
    if cell.system == "point_mass":
        gains = {"k1": 3.0, "k2": 3.0, "alpha_e": 0.2, "k_F0": 1.0}
        disc = BarrierParams(Obstacle((2.0, 0.1), 0.5), **gains)
        return PointMassScenario(
            "authority", "point mass at a disc", (disc,),
            u_max=u_max, v0=(math.sqrt(2.0 * cell.kinetic), 0.0), dt=cell.dt,
            duration=DURATION["point_mass"], compile="vm",
        )  # fmt: skip
    raise ValueError(f"unknown system {cell.system!r}; valid: {SYSTEMS}")


def _system(sc: Any):
    return sc.arm.system if hasattr(sc, "arm") else sc.system


def requirement(cell: Cell) -> float:
    """Peak max(0, c) / ||a||_1 of the obstacle's HOCBF row along QP (13)'s run at the base
    bound (samples while b >= 0)."""
    sc = base_scenario(cell, BASE_U_MAX[cell.system])
    flt = sc.safety_filter(REQUIREMENT_METHOD)
    traj = simulate(_system(sc), sc.controller(), flt, x0=sc.x0, dt=sc.dt, duration=sc.duration)
    bar = sc.position_barriers[0]
    peak = 0.0
    for x in traj.x:
        if bar.value(x) < 0:
            break
        a, c = bar.constraint(x)
        peak = max(peak, max(c, 0.0) / max(np.abs(a).sum(), 1e-12))
    return peak


def start_assumptions(sc: Any) -> bool:
    """Theorem 1 at x0 for the paper's method: b_F(x0) > 0 and x0 in b_F's source set."""
    flt = sc.safety_filter("proposed")
    x0 = sc.x0
    if flt.b_F(0.0, x0) <= 0:
        return False
    if hasattr(sc, "arm"):
        return energy_barrier_at_start(sc) >= 0
    bar = sc.position_barriers[0]
    return bool(bar.value(x0) >= 0 and bar.psi(x0)[1] >= 0)


def run_one(cell: Cell, method: str, u_max: float, req: float, holds: bool) -> RunRecord:
    sc = base_scenario(cell, u_max)
    res = run(sc, method) if cell.system == "arm" else run_point_mass(sc, method)
    traj, m = res.trajectory, res.metrics
    b_F = traj.info.get("b_F")
    crossings = 0
    if b_F is not None:
        b_F = np.asarray(b_F, dtype=float).reshape(len(b_F), -1)
        crossings = int(np.sum((b_F[:-1] > 0) & (b_F[1:] <= 0)))
    jumps = np.abs(np.diff(traj.u, axis=0)).max() if len(traj.u) > 1 else 0.0
    return RunRecord(
        system=cell.system, method=method, ratio=cell.ratio, kinetic=cell.kinetic, dt=cell.dt,
        u_max=u_max, requirement=req, assumptions_hold=holds, n_steps=int(m["n_steps"]),
        infeasible_steps=int(m["infeasible_qps"]), min_b=float(min(m["min_b"])),
        max_input_jump=float(jumps), b_F_zero_crossings=crossings,
        k_F_max=float("nan") if m["k_F_max"] is None else float(m["k_F_max"]),
        intervention=float(np.mean(np.linalg.norm(traj.u - traj.u_nom, axis=1))),
        step_us=float("nan") if m["step_us_median"] is None else float(m["step_us_median"]),
    )  # fmt: skip


def _cell_runs(cell: Cell, methods: Sequence[str]) -> list[RunRecord]:
    req = requirement(cell)
    u_max = cell.ratio * req
    if not u_max > 0:  # the nominal run never asks anything of the box
        return []
    holds = start_assumptions(base_scenario(cell, u_max))
    return [run_one(cell, m, u_max, req, holds) for m in methods]


def cells(
    systems: Sequence[str] = SYSTEMS, ratios: Sequence[float] = RATIOS,
    kinetic: dict | None = None, dts: dict | None = None,
) -> list[Cell]:  # fmt: skip
    """The grid: every system x ratio x kinetic energy x dt."""
    kinetic, dts = kinetic or KINETIC, dts or DTS
    bad = [s for s in systems if s not in SYSTEMS]
    if bad:
        raise ValueError(f"unknown system(s) {bad}; valid: {list(SYSTEMS)}")
    return [
        Cell(s, float(r), float(k), float(d))
        for s in systems for r in ratios for k in kinetic[s] for d in dts[s]
    ]  # fmt: skip


def run_authority(
    grid: Sequence[Cell] | None = None, workers: int | None = None,
    methods: dict[str, Sequence[str]] | None = None,
) -> tuple[list[RunRecord], float]:  # fmt: skip
    """Run every cell with every method of its system; returns (records, wall [s])."""
    grid = cells() if grid is None else list(grid)
    methods = methods or METHODS
    workers = (os.cpu_count() or 1) if workers is None else workers
    started = time.perf_counter()
    if workers == 1:
        out = [_cell_runs(c, methods[c.system]) for c in grid]
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            out = list(pool.map(_cell_runs, grid, [methods[c.system] for c in grid]))
    return [r for rs in out for r in rs], time.perf_counter() - started
