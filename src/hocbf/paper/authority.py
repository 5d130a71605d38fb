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

Each system's sweep is a study family (``stress_authority_arm``, ``stress_authority_point_mass``,
hocbf's ``hocbf.families`` entry points) whose grid parameters are ratio, kinetic energy and
dt; :func:`run_authority` runs both studies on one pool of the studies engine.
"""

from __future__ import annotations

import dataclasses
import io
import math
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hocbf.paper.families import ArmStudyScenario
from hocbf.paper.scenarios.arm import BarrierParams
from hocbf.paper.scenarios.point_mass import PointMassScenario, measure_point_mass
from hocbf.paper.scenarios.registry import get_scenario
from hocbf.paper.scenarios.run_result import Obstacle
from hocbf.paper.scenarios.runner import measure as measure_arm
from hocbf.paper.stress import energy_barrier_at_start
from hocbf.sim.simulate import simulate
from hocbf.sim.trajectory import Trajectory
from hocbf.studies.backends import LocalBackend
from hocbf.studies.family import Family
from hocbf.studies.parameters import POSITIVE, Domain, Parameter
from hocbf.studies.result import StudyResult
from hocbf.studies.run import run_study
from hocbf.studies.spec import parse_spec
from hocbf.studies.store import StudyStore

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


# --- each system's sweep as a study family ------------------------------------------------

NO_REQUIREMENT = "the nominal run asks nothing of the box (requirement 0)"


# A cell's scenario at u_max = ratio x requirement, with what every method's run of the
# cell shares (from the base-bound run): the requirement [N m] or [N] and whether
# Theorem 1's assumptions hold at x0.
@dataclass(frozen=True)
class AuthorityArmScenario(ArmStudyScenario):
    requirement: float = math.nan
    assumptions_hold: bool = False


@dataclass(frozen=True)
class AuthorityPointMassScenario(PointMassScenario):
    requirement: float = math.nan
    assumptions_hold: bool = False


@lru_cache(maxsize=64)
def cell_bound(cell: Cell) -> tuple[float, float, bool]:
    """(requirement, u_max, assumptions hold) of ``cell``: computed once per process, not
    per method."""
    req = requirement(cell)
    u_max = cell.ratio * req
    return req, u_max, u_max > 0 and start_assumptions(base_scenario(cell, u_max))


class AuthorityFamily(Family):
    """The sweep of one system: grid parameters ratio, kinetic, dt; its methods. ``measure``
    adds what a :class:`RunRecord` reads beyond the generic metrics."""

    def __init__(self, system: str) -> None:
        self.system = system
        self.name = f"stress_authority_{system}"
        self.description = f"authority sweep on the {system}: u_max = ratio x requirement"
        self.methods = METHODS[system]
        self.parameters = (
            Parameter("ratio", 1.0, "1", "u_max / requirement", POSITIVE),
            Parameter("kinetic", KINETIC[system][0], "J", "initial kinetic energy", POSITIVE),
            Parameter("dt", DTS[system][0], "s", "sampling period", Domain(0.0, 0.1, True)),
        )

    def build(self, inputs: dict[str, Any]) -> Any:
        cell = Cell(self.system, *(float(inputs[k]) for k in ("ratio", "kinetic", "dt")))
        req, u_max, holds = cell_bound(cell)
        if not u_max > 0:
            raise ValueError(NO_REQUIREMENT)
        sc = base_scenario(cell, u_max)
        kind = AuthorityArmScenario if self.system == "arm" else AuthorityPointMassScenario
        fields = {f.name: getattr(sc, f.name) for f in dataclasses.fields(sc)}
        return kind(**fields, requirement=req, assumptions_hold=holds)

    def measure(self, setup: Any, method: str, traj: Trajectory) -> StudyResult:
        measure = measure_arm if self.system == "arm" else measure_point_mass
        result = measure(setup, method, traj).as_study_result()
        b_F = traj.info.get("b_F")
        crossings = 0
        if b_F is not None:
            b_F = np.asarray(b_F, dtype=float).reshape(len(b_F), -1)
            crossings = int(np.sum((b_F[:-1] > 0) & (b_F[1:] <= 0)))
        jumps = np.abs(np.diff(traj.u, axis=0)).max() if len(traj.u) > 1 else 0.0
        extras = {
            "u_max": setup.u_max,
            "requirement": setup.requirement,
            "assumptions_hold": bool(setup.assumptions_hold),
            "max_input_jump": float(jumps),
            "b_F_zero_crossings": crossings,
        }
        return StudyResult(traj, result.barrier_values, result.min_b, {**result.extras, **extras})


ARM = AuthorityFamily("arm")
POINT_MASS = AuthorityFamily("point_mass")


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
    methods: dict[str, Sequence[str]] | None = None, stream: TextIO | None = sys.stderr,
    db_dir: str | Path | None = None,
) -> tuple[list[RunRecord], float]:  # fmt: skip
    """Run every cell with every method of its system; returns (records, wall [s]).

    Each system's cells must be a full grid (every ratio x kinetic x dt given): they run
    as one study on a pool shared by both. ``db_dir``: where the study databases go
    (``authority_<system>-<spec hash>.sqlite``; a re-run resumes); None: a temporary folder.
    ``stream``: the studies' progress bars (None: silence).
    """
    grid = cells() if grid is None else list(grid)
    methods = methods or METHODS
    started = time.perf_counter()
    executor = LocalBackend(workers, persistent=True)
    records: list[RunRecord] = []
    try:
        with tempfile.TemporaryDirectory(prefix="hocbf-authority-") as scratch:
            folder = Path(scratch if db_dir is None else db_dir)
            for system in dict.fromkeys(c.system for c in grid):
                if not methods[system]:  # e.g. --methods naming only the other's methods
                    continue
                group = [c for c in grid if c.system == system]
                spec = _spec(system, group, methods[system])
                db = folder / f"authority_{system}-{spec.digest()[:12]}.sqlite"
                out = io.StringIO() if stream is None else stream
                run_study(spec, db, stream=out, executor=executor)
                with StudyStore.open(db) as store:
                    records += _records(system, group, methods[system], store.rows())
    finally:
        executor.close()
    return records, time.perf_counter() - started


def _spec(system: str, group: Sequence[Cell], methods: Sequence[str]):
    axes = {k: sorted({getattr(c, k) for c in group}) for k in ("ratio", "kinetic", "dt")}
    if len(group) != math.prod(len(v) for v in axes.values()) or len(set(group)) != len(group):
        raise ValueError(f"the {system} cells must be a grid: every ratio x kinetic x dt once")
    if not methods or any(m not in METHODS[system] for m in methods):
        raise ValueError(f"{system}: methods must be some of {list(METHODS[system])}")
    data = {
        "name": f"authority_{system}", "family": f"stress_authority_{system}", "seed": 0,
        "n_rollouts": len(group), "methods": list(methods),
        "parameters": {k: {"distribution": "grid", "values": v} for k, v in axes.items()},
    }  # fmt: skip
    return parse_spec(data, f"authority sweep ({system})")


def _records(system: str, group: Sequence[Cell], methods: Sequence[str], rows) -> list[RunRecord]:
    """The rows as records, in the order of ``group`` then ``methods``; a cell whose nominal
    run asks nothing of the box has none (any other failed run is an error)."""
    by_key = {}
    for r in rows:
        if r["status"] != "ok":
            if r["error"].endswith(NO_REQUIREMENT):
                continue
            raise ValueError(f"authority {system} {r['inputs']} / {r['method']}: {r['error']}")
        i = r["inputs"]
        by_key[(i["ratio"], i["kinetic"], i["dt"], r["method"])] = r
    out = []
    for c in group:
        for method in methods:
            r = by_key.get((c.ratio, c.kinetic, c.dt, method))
            if r is None:
                continue
            m = r["metrics"]
            out.append(RunRecord(
                system=system, method=method, ratio=c.ratio, kinetic=c.kinetic, dt=c.dt,
                u_max=float(m["u_max"]), requirement=float(m["requirement"]),
                assumptions_hold=bool(m["assumptions_hold"]), n_steps=int(r["n_steps"]),
                infeasible_steps=int(r["infeasible_qps"]), min_b=float(r["min_b"]),
                max_input_jump=float(m["max_input_jump"]),
                b_F_zero_crossings=int(m["b_F_zero_crossings"]),
                k_F_max=math.nan if m["k_F_max"] is None else float(m["k_F_max"]),
                intervention=float(r["intervention_mean"]),
                step_us=math.nan if r["solve_us_median"] is None else float(r["solve_us_median"]),
            ))  # fmt: skip
    return out
