"""Stress maps: a 2-D sweep of the arm scenario, every cell run with every method.

A :class:`Sweep` names two axes, each setting one :class:`ArmScenario` field (through
``dataclasses.replace``) from a value. Each sweep is a study family (``stress_<sweep>``,
registered through hocbf's ``hocbf.families`` entry points) whose parameters are its axes
and horizon; :func:`run_sweep` runs the grid of cells with every method as a study (a
spec whose axes are grid parameters: one pool, one progress bar, an SQLite database that a
re-run resumes) and returns a :class:`~hocbf.paper.stress_report.StressResult` that the
CSV, the markdown summary and the heat maps (``hocbf.paper.figures.stress``) read. A
cell's numbers depend only on its scenario and method (the simulation is deterministic),
never on the worker count; only ``wall_s`` varies between runs.
"""

from __future__ import annotations

import dataclasses
import io
import math
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hocbf.paper.families import ArmStudyScenario
from hocbf.paper.scenarios.arm import METHODS, ArmScenario
from hocbf.paper.scenarios.registry import OBSTACLE_1, get_scenario
from hocbf.paper.scenarios.run_result import Obstacle
from hocbf.paper.scenarios.runner import measure as measure_arm
from hocbf.paper.stress_report import CellResult, StressResult
from hocbf.sim.trajectory import Trajectory
from hocbf.studies.family import Family
from hocbf.studies.parameters import POSITIVE, REAL, Domain, Parameter
from hocbf.studies.result import StudyResult
from hocbf.studies.run import run_study
from hocbf.studies.spec import StudySpec, parse_spec
from hocbf.studies.store import StudyStore


@dataclass(frozen=True)
class Axis:
    """One swept quantity: ``values(n)`` spans [lo, hi]; ``apply(scenario, v)`` sets it."""

    name: str
    label: str  # axis label with units, for plots and tables
    unit: str
    lo: float
    hi: float
    apply: Callable[[ArmScenario, float], ArmScenario]
    domain: Domain = REAL

    def values(self, n: int) -> np.ndarray:
        return np.linspace(self.lo, self.hi, n)


@dataclass(frozen=True)
class Sweep:
    """A named 2-D sweep over a base scenario; ``duration`` is its default horizon [s]."""

    name: str
    description: str
    base: ArmScenario
    x: Axis
    y: Axis
    duration: float

    def scenario(self, x: float, y: float, duration: float | None = None) -> ArmScenario:
        """The base scenario with both axes set (a fresh object, nothing cached)."""
        sc = self.y.apply(self.x.apply(self.base, float(x)), float(y))
        return dataclasses.replace(
            sc,
            name=f"{self.name}[{self.x.name}={x:.6g},{self.y.name}={y:.6g}]",
            duration=self.duration if duration is None else duration,
        )


# --- the two sweeps ----------------------------------------------------------------------


def set_initial_speed(sc: ArmScenario, speed: float) -> ArmScenario:
    """Start with joint 1 turning at ``speed`` [rad/s] (towards obstacle 1 when > 0)."""
    return dataclasses.replace(sc, qd0=(speed, 0.0, 0.0))


def set_torque_bound(sc: ArmScenario, u_max: float) -> ArmScenario:
    """The constant symmetric bound |u_j| <= u_max [N m]."""
    return dataclasses.replace(sc, u_max=u_max)


@lru_cache(maxsize=1)
def crossing_line() -> tuple[tuple[float, float], tuple[float, float]]:
    """(point, unit normal) of the line the obstacle sweep moves the centre along [m].

    The line passes through the paper's obstacle-1 centre (-1, 2) and is normal to the
    end-effector path of the joint reference at its point closest to that centre, so it
    crosses the path there; the normal points away from the arm's base. The path does not
    depend on the reference's duration.
    """
    case1 = get_scenario("case1")
    ref = case1.reference()
    t = np.linspace(0.0, ref.duration, 4001)
    ee = np.array([case1.arm.end_effector(q) for q in ref.path(t)])
    centre = np.asarray(OBSTACLE_1.obstacle.center, dtype=float)
    k = int(np.argmin(np.linalg.norm(ee - centre, axis=1)))
    tangent = ee[min(k + 1, len(t) - 1)] - ee[max(k - 1, 0)]
    tangent /= np.linalg.norm(tangent)
    normal = np.array([tangent[1], -tangent[0]])
    if normal @ centre < 0:  # orient it away from the arm's base at the origin
        normal = -normal
    return (float(centre[0]), float(centre[1])), (float(normal[0]), float(normal[1]))


def set_obstacle_offset(sc: ArmScenario, offset: float) -> ArmScenario:
    """Move obstacle 1's centre ``offset`` [m] along :func:`crossing_line` (0: paper's)."""
    (px, py), (nx, ny) = crossing_line()
    return _replace_obstacle(sc, center=(px + offset * nx, py + offset * ny))


def set_obstacle_radius(sc: ArmScenario, radius: float) -> ArmScenario:
    """Obstacle 1's radius [m]."""
    return _replace_obstacle(sc, radius=radius)


def _replace_obstacle(sc: ArmScenario, **changes: Any) -> ArmScenario:
    first, *rest = sc.barriers
    obstacle: Obstacle = dataclasses.replace(first.obstacle, **changes)
    return dataclasses.replace(sc, barriers=(dataclasses.replace(first, obstacle=obstacle), *rest))


# Both start from the stress variants (case 1's obstacle, 3 s reference). From rest no
# method's QP went infeasible anywhere on a torque-bound x reference-duration grid (docs),
# so the speed sweep varies the initial joint-1 speed; the obstacle sweep keeps
# stress_moving_start_ae5 (q1'(0) = 1 rad/s, |u_j| <= 1 N m, alpha_e = 5, with which the
# proposed method starts inside its set b_D >= 0).
SWEEPS: dict[str, Sweep] = {
    s.name: s
    for s in (
        Sweep(
            "speed_bound",
            "case 1's obstacle with the paper's parameters (alpha_e = 1) and the 3 s "
            "reference, started with joint 1 turning at q1'(0) towards the obstacle, under "
            "a constant torque bound |u_j| <= u_max",
            dataclasses.replace(get_scenario("stress_moving_start"), qd0=(0.0, 0.0, 0.0)),
            Axis(
                "qd1_0",
                "initial joint-1 speed q1'(0) [rad/s]",
                "rad/s",
                0.0,
                2.0,
                set_initial_speed,
            ),
            Axis("u_max", "torque bound u_max [N m]", "N m", 0.5, 5.0, set_torque_bound, POSITIVE),
            duration=2.5,
        ),
        Sweep(
            "obstacle",
            "stress_moving_start_ae5 (q1'(0) = 1 rad/s, |u_j| <= 1 N m, alpha_e = 5, 3 s "
            "reference) with obstacle 1 moved along the normal to the reference path "
            "through (-1, 2) (offset > 0 away from the arm's base) and resized",
            get_scenario("stress_moving_start_ae5"),
            Axis(
                "offset",
                "obstacle offset across the path [m]",
                "m",
                -0.25,
                0.25,
                set_obstacle_offset,
            ),
            Axis("radius", "obstacle radius [m]", "m", 0.05, 0.25, set_obstacle_radius, POSITIVE),
            duration=2.5,
        ),
    )
}


def get_sweep(name: str) -> Sweep:
    """The sweep called ``name``; a clear error lists the valid names."""
    try:
        return SWEEPS[name]
    except KeyError:
        raise ValueError(f"unknown sweep {name!r}; valid sweeps: {sorted(SWEEPS)}") from None


def check_methods(methods: Sequence[str] | None) -> tuple[str, ...]:
    """``methods`` (default: every name in METHODS, read now), each checked."""
    if methods is None:
        return tuple(METHODS)
    methods = tuple(methods)
    if not methods:
        raise ValueError(f"no methods given; valid methods: {list(METHODS)}")
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ValueError(f"unknown method(s) {bad}; valid methods: {list(METHODS)}")
    return methods


# --- the sweeps as study families --------------------------------------------------------


class StressFamily(Family):
    """A sweep as a study family: parameters its two axes (default: each axis's start) and
    the horizon; every arm method. A cell's filters run in CasADi's VM (built once for one
    short run, a C compile would cost more); ``measure`` is the arm's, plus the cell's
    ``min_clearance`` [m] and ``b_D0`` (:func:`energy_barrier_at_start`) as extras."""

    methods = METHODS

    def __init__(self, sweep: Sweep) -> None:
        self.sweep = sweep
        self.name = f"stress_{sweep.name}"
        self.description = f"stress sweep {sweep.name!r}: {sweep.description}"
        self.parameters = tuple(
            Parameter(a.name, a.lo, a.unit, a.label, a.domain) for a in (sweep.x, sweep.y)
        ) + (Parameter("duration", sweep.duration, "s", "horizon of a cell's run", POSITIVE),)

    def build(self, inputs: dict[str, Any]) -> ArmStudyScenario:
        sw = self.sweep
        sc = sw.scenario(inputs[sw.x.name], inputs[sw.y.name], float(inputs["duration"]))
        fields = {f.name: getattr(sc, f.name) for f in dataclasses.fields(sc)}
        return ArmStudyScenario(**{**fields, "compile": "vm"})

    def measure(self, setup: Any, method: str, traj: Trajectory) -> StudyResult:
        result = measure_arm(setup, method, traj).as_study_result()
        radii = [o.radius for o in setup.obstacles]
        clearance = min(
            math.sqrt(max(b + r * r, 0.0)) - r for b, r in zip(result.min_b, radii, strict=True)
        )
        extras = {
            "min_clearance": float(clearance),
            "b_D0": energy_barrier_at_start(setup, traj.x[0]),
        }
        return StudyResult(traj, result.barrier_values, result.min_b, {**result.extras, **extras})


SPEED_BOUND = StressFamily(SWEEPS["speed_bound"])
OBSTACLE = StressFamily(SWEEPS["obstacle"])


def energy_barrier_at_start(sc: ArmScenario, x0: Any = None) -> float:
    """min_i b_D,i(x0) = -1/2 qd0^T M(q0) qd0 + alpha_e,i b_i(q0) (eq. 49); x0 defaults to
    the scenario's."""
    x0 = sc.x0 if x0 is None else np.asarray(x0, dtype=float)
    ee = sc.arm.end_effector(x0[:3])
    kinetic = sc.arm.kinetic_energy(x0)
    b0 = [
        float(np.sum((ee - np.asarray(p.obstacle.center)) ** 2)) - p.obstacle.radius**2
        for p in sc.barriers
    ]
    return min(-kinetic + p.alpha_e * b for p, b in zip(sc.barriers, b0, strict=True))


# --- running ------------------------------------------------------------------------------


def sweep_spec(sweep: Sweep, grid: int, methods: Sequence[str], duration: float) -> StudySpec:
    """The study of a ``grid`` x ``grid`` sweep: both axes grid parameters, every cell once."""
    axis = {a.name: [float(v) for v in a.values(grid)] for a in (sweep.x, sweep.y)}
    data = {
        "name": f"stress_{sweep.name}",
        "family": f"stress_{sweep.name}",
        "seed": 0,
        "n_rollouts": grid * grid,
        "methods": list(methods),
        "parameters": {
            **{k: {"distribution": "grid", "values": v} for k, v in axis.items()},
            "duration": float(duration),
        },
    }
    return parse_spec(data, f"stress sweep {sweep.name!r}")


def run_sweep(
    sweep: Sweep | str,
    grid: int = 6,
    methods: Sequence[str] | None = None,
    workers: int | None = None,
    duration: float | None = None,
    stream: TextIO | None = sys.stderr,
    db_dir: str | Path | None = None,
    executor: Any = None,
) -> StressResult:
    """Run every cell of a ``grid`` x ``grid`` sweep with every method, as a study.

    Args:
        sweep: a Sweep or the name of one in :data:`SWEEPS`.
        grid: points per axis (>= 2).
        methods: method names (default: all of METHODS at call time), in the order the
            result lists them.
        workers: processes (default: every core); 1 runs in this process.
        duration: horizon [s] (default: the sweep's).
        stream: where the study's progress bar goes; None for silence.
        db_dir: the folder of the study database, ``stress_<sweep>-<spec hash>.sqlite`` (a
            re-run with the same arguments resumes it); None: a temporary one, deleted after.
        executor: a studies backend to run on instead of a new pool of ``workers`` (e.g.
            one persistent :class:`~hocbf.studies.backends.LocalBackend` for several sweeps).

    Raises:
        ValueError: a bad argument, or a cell that could not run (its message).
    """
    sweep = get_sweep(sweep) if isinstance(sweep, str) else sweep
    methods = check_methods(methods)
    if not (isinstance(grid, int) and grid >= 2):
        raise ValueError(f"grid must be an integer >= 2 (points per axis), got {grid!r}")
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite horizon > 0 [s], got {duration!r}")
    spec = sweep_spec(sweep, grid, methods, sweep.duration if duration is None else duration)
    with tempfile.TemporaryDirectory(prefix="hocbf-stress-") as scratch:
        folder = Path(scratch if db_dir is None else db_dir)
        path = folder / f"stress_{sweep.name}-{spec.digest()[:12]}.sqlite"
        out = io.StringIO() if stream is None else stream
        wall = run_study(spec, path, workers=workers, stream=out, executor=executor).wall_s
        with StudyStore.open(path) as store:
            rows = store.rows()
    return stress_result(sweep, spec, methods, rows, wall)


def stress_result(
    sweep: Sweep, spec: StudySpec, methods: Sequence[str], rows: Sequence[dict], wall: float
) -> StressResult:
    """The cells of a sweep's study rows, ordered by (iy, ix, ``methods``)."""
    xs, ys = (np.array(spec.parameters[a.name].options) for a in (sweep.x, sweep.y))
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        r = failed[0]
        raise ValueError(
            f"stress {sweep.name}: {len(failed)} cell run(s) failed, first {r['inputs']} / "
            f"{r['method']}: {r['error']}"
        )
    cells = []
    for r in rows:
        m, inputs = r["metrics"], r["inputs"]
        x, y = inputs[sweep.x.name], inputs[sweep.y.name]
        cells.append(
            CellResult(
                ix=int(np.flatnonzero(xs == x)[0]),
                iy=int(np.flatnonzero(ys == y)[0]),
                x=float(x),
                y=float(y),
                method=r["method"],
                infeasible_steps=int(r["infeasible_qps"]),
                n_steps=int(r["n_steps"]),
                min_b=float(r["min_b"]),
                min_clearance=float(m["min_clearance"]),
                b_D0=float(m["b_D0"]),
                remark2_steps=int(m["remark2_steps"]),
                max_abs_u=float(r["max_abs_u"]),
                rms_tracking_error=float(m["rms_tracking_error"]),
                wall_s=float(r["wall_s"]),
            )
        )
    order = {name: i for i, name in enumerate(methods)}
    cells.sort(key=lambda c: (c.iy, c.ix, order[c.method]))
    return StressResult(
        sweep=sweep,
        duration=float(spec.parameters["duration"].value),
        x_values=xs,
        y_values=ys,
        methods=tuple(methods),
        cells=tuple(cells),
        wall_s=wall,
    )
