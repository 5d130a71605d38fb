"""Stress maps: a 2-D sweep of the arm scenario, every cell run with every method.

A :class:`Sweep` names two axes, each setting one :class:`ArmScenario` field (through
``dataclasses.replace``) from a value; :func:`run_sweep` runs the grid of cells with every
method in a process pool and returns a :class:`StressResult` that the CSV, the markdown
summary and the heat maps (``hocbf.paper.figures.stress``) read. A cell's numbers depend only
on its scenario and method (the simulation is deterministic), never on the worker count;
only ``wall_s`` varies between runs.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hocbf.paper.scenarios.arm import METHODS, ArmScenario
from hocbf.paper.scenarios.registry import OBSTACLE_1, get_scenario
from hocbf.paper.scenarios.run_result import Obstacle
from hocbf.paper.scenarios.runner import run

NO_QP_METHODS = ("unfiltered",)  # methods without a QP: no infeasibility to count
CSV_COLUMNS = (
    "x_name",
    "x",
    "y_name",
    "y",
    "method",
    "infeasible_fraction",
    "infeasible_steps",
    "n_steps",
    "min_b",
    "min_clearance",
    "b_D0",
    "remark2_steps",
    "max_abs_u",
    "rms_tracking_error",
    "wall_s",
)


@dataclass(frozen=True)
class Axis:
    """One swept quantity: ``values(n)`` spans [lo, hi]; ``apply(scenario, v)`` sets it."""

    name: str
    label: str  # axis label with units, for plots and tables
    lo: float
    hi: float
    apply: Callable[[ArmScenario, float], ArmScenario]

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
            Axis("qd1_0", "initial joint-1 speed q1'(0) [rad/s]", 0.0, 2.0, set_initial_speed),
            Axis("u_max", "torque bound u_max [N m]", 0.5, 5.0, set_torque_bound),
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
                -0.25,
                0.25,
                set_obstacle_offset,
            ),
            Axis("radius", "obstacle radius [m]", 0.05, 0.25, set_obstacle_radius),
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


# --- results ------------------------------------------------------------------------------


@dataclass(frozen=True)
class CellResult:
    """One (cell, method) run.

    Attributes:
        ix, iy: grid indices; x, y: axis values.
        method: method name.
        infeasible_steps: steps whose QP was certified infeasible, of ``n_steps``.
        min_b: min over the run (samples and between them) and obstacles of b_i [m^2].
        min_clearance: the same as a distance, min_i (|p - c_i| - r_i) [m].
        b_D0: min_i of the energy barrier b_D,i = -1/2 qd^T M qd + alpha_e,i b_i at x(0)
            (eq. 49); < 0 means the proposed method starts outside its safe set, where
            its guarantee does not apply. The same for every method of a cell.
        remark2_steps: steps where Remark 2 fired.
        max_abs_u: max |u_j| over the run [N m]; rms_tracking_error [rad].
        wall_s: wall time of the run [s] (the only field that is not deterministic).
    """

    ix: int
    iy: int
    x: float
    y: float
    method: str
    infeasible_steps: int
    n_steps: int
    min_b: float
    min_clearance: float
    b_D0: float
    remark2_steps: int
    max_abs_u: float
    rms_tracking_error: float
    wall_s: float

    @property
    def has_qp(self) -> bool:
        return self.method not in NO_QP_METHODS

    @property
    def infeasible_fraction(self) -> float:
        """Fraction of steps with a certified-infeasible QP; NaN for a method without QP."""
        return self.infeasible_steps / self.n_steps if self.has_qp else math.nan

    @property
    def unsafe(self) -> bool:
        return self.min_b < 0.0

    def row(self, x_name: str, y_name: str) -> dict[str, Any]:
        """The CSV row (``CSV_COLUMNS``); infeasibility fields empty without a QP."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        row = {"x_name": x_name, "y_name": y_name, **fields}
        row["infeasible_fraction"] = self.infeasible_fraction if self.has_qp else ""
        if not self.has_qp:
            row["infeasible_steps"] = ""
        return {k: row[k] for k in CSV_COLUMNS}


@dataclass(frozen=True)
class StressResult:
    """Every cell of a sweep run with every method.

    Attributes:
        sweep: the sweep; duration: the horizon used [s].
        x_values (nx,), y_values (ny,): the grid.
        methods: in the order given; cells: ordered by (iy, ix, method).
        wall_s: wall time of the whole sweep [s].
    """

    sweep: Sweep
    duration: float
    x_values: np.ndarray
    y_values: np.ndarray
    methods: tuple[str, ...]
    cells: tuple[CellResult, ...]
    wall_s: float

    def grid(self, method: str, metric: str) -> np.ndarray:
        """(ny, nx) values of ``metric`` (a CellResult field or property) for ``method``."""
        if method not in self.methods:
            raise ValueError(f"method {method!r} not in this result; has {list(self.methods)}")
        out = np.full((len(self.y_values), len(self.x_values)), np.nan)
        for c in self.cells:
            if c.method == method:
                out[c.iy, c.ix] = float(getattr(c, metric))
        return out

    def rows(self) -> list[dict[str, Any]]:
        return [c.row(self.sweep.x.name, self.sweep.y.name) for c in self.cells]


# --- running ------------------------------------------------------------------------------


def run_cell(ix: int, iy: int, x: float, y: float, method: str, sc: ArmScenario) -> CellResult:
    """Run one cell's scenario with one method and reduce it to a CellResult."""
    started = time.perf_counter()
    # a cell's filters are built once for one short run: the VM beats a C compile here
    res = run(dataclasses.replace(sc, compile="vm"), method)
    wall = time.perf_counter() - started
    m = res.metrics
    radii = [o.radius for o in sc.obstacles]
    clearance = min(
        math.sqrt(max(b + r * r, 0.0)) - r for b, r in zip(m["min_b"], radii, strict=True)
    )
    return CellResult(
        ix=ix,
        iy=iy,
        x=float(x),
        y=float(y),
        method=method,
        infeasible_steps=int(m["infeasible_qps"]),
        n_steps=int(m["n_steps"]),
        min_b=float(min(m["min_b"])),
        min_clearance=float(clearance),
        b_D0=energy_barrier_at_start(sc),
        remark2_steps=int(m["remark2_steps"]),
        max_abs_u=float(m["max_abs_u"]),
        rms_tracking_error=float(m["rms_tracking_error"]),
        wall_s=wall,
    )


def energy_barrier_at_start(sc: ArmScenario) -> float:
    """min_i b_D,i(x0) = -1/2 qd0^T M(q0) qd0 + alpha_e,i b_i(q0) (eq. 49)."""
    ee = sc.arm.end_effector(sc.x0[:3])
    kinetic = sc.arm.kinetic_energy(sc.x0)
    b0 = [
        float(np.sum((ee - np.asarray(p.obstacle.center)) ** 2)) - p.obstacle.radius**2
        for p in sc.barriers
    ]
    return min(-kinetic + p.alpha_e * b for p, b in zip(sc.barriers, b0, strict=True))


def run_sweep(
    sweep: Sweep | str,
    grid: int = 6,
    methods: Sequence[str] | None = None,
    workers: int | None = None,
    duration: float | None = None,
    stream: TextIO | None = sys.stderr,
) -> StressResult:
    """Run every cell of a ``grid`` x ``grid`` sweep with every method.

    Args:
        sweep: a Sweep or the name of one in :data:`SWEEPS`.
        grid: points per axis (>= 2).
        methods: method names (default: all of METHODS at call time).
        workers: processes (default: every core); 1 runs in this process.
        duration: horizon [s] (default: the sweep's).
        stream: where progress goes (cells done / total, rate, ETA); None for silence.
    """
    sweep = get_sweep(sweep) if isinstance(sweep, str) else sweep
    methods = check_methods(methods)
    if not (isinstance(grid, int) and grid >= 2):
        raise ValueError(f"grid must be an integer >= 2 (points per axis), got {grid!r}")
    workers = (os.cpu_count() or 1) if workers is None else workers
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite horizon > 0 [s], got {duration!r}")
    xs, ys = sweep.x.values(grid), sweep.y.values(grid)
    tasks = [
        (ix, iy, float(x), float(y), method, sweep.scenario(x, y, duration))
        for iy, y in enumerate(ys)
        for ix, x in enumerate(xs)
        for method in methods
    ]
    progress = _Progress(sweep.name, len(tasks), stream)
    started = time.perf_counter()
    results: list[CellResult | None] = [None] * len(tasks)
    if workers == 1:
        for i, task in enumerate(tasks):
            results[i] = run_cell(*task)
            progress.tick()
    else:
        with ProcessPoolExecutor(max_workers=min(workers, len(tasks))) as pool:
            futures = {pool.submit(run_cell, *task): i for i, task in enumerate(tasks)}
            try:
                for future in as_completed(futures):
                    results[futures[future]] = future.result()
                    progress.tick()
            except BaseException:  # a failed cell or Ctrl-C: do not run the queued rest
                pool.shutdown(cancel_futures=True)
                raise
    return StressResult(
        sweep=sweep,
        duration=tasks[0][5].duration,
        x_values=xs,
        y_values=ys,
        methods=methods,
        cells=tuple(r for r in results if r is not None),
        wall_s=time.perf_counter() - started,
    )


class _Progress:
    """Runs done / total, rate and ETA on ``stream``: in place on a terminal, else a line
    about every 5 %."""

    def __init__(self, label: str, total: int, stream: TextIO | None) -> None:
        self.label, self.total, self.stream = label, total, stream
        self.done, self.started = 0, time.perf_counter()
        self.every = max(1, total // 20)

    def tick(self) -> None:
        self.done += 1
        if self.stream is None:
            return
        tty = self.stream.isatty()
        if not tty and self.done % self.every and self.done != self.total:
            return
        elapsed = time.perf_counter() - self.started
        rate = self.done / elapsed if elapsed > 0 else math.inf
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        text = (
            f"stress {self.label}: {self.done}/{self.total} cell runs, "
            f"{rate:.2f} runs/s, ETA {eta:.0f} s, elapsed {elapsed:.0f} s"
        )
        end = "\n" if not tty or self.done == self.total else ""
        self.stream.write(("\r" if tty else "") + text + end)
        self.stream.flush()


# --- outputs ------------------------------------------------------------------------------


def write_csv(result: StressResult, path: str | Path) -> Path:
    """One row per cell and method, columns :data:`CSV_COLUMNS`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(result.rows())
    return path


def summary_markdown(result: StressResult) -> str:
    """Per method: cells with infeasible QPs, unsafe cells, the worst cell of each."""
    sw = result.sweep
    n_cells = len(result.x_values) * len(result.y_values)
    lines = [
        f"## Sweep `{sw.name}`",
        "",
        f"{sw.description}.",
        f"x: {sw.x.label}, {sw.x.lo:g} to {sw.x.hi:g}; y: {sw.y.label}, {sw.y.lo:g} to "
        f"{sw.y.hi:g}; {len(result.x_values)} x {len(result.y_values)} cells, horizon "
        f"{result.duration:g} s, 1 ms steps; {result.wall_s:.0f} s wall.",
        "",
        "| method | cells with infeasible QPs | max infeasible fraction (at x, y) | "
        "unsafe cells (min b < 0) | lowest min b [m^2] (at x, y) | cells with Remark 2 |",
        "|---|---|---|---|---|---|",
    ]
    for method in result.methods:
        cells = [c for c in result.cells if c.method == method]
        worst_b = min(cells, key=lambda c: c.min_b)
        unsafe = sum(c.unsafe for c in cells)
        remark2 = sum(c.remark2_steps > 0 for c in cells)
        if cells[0].has_qp:
            infeasible = f"{sum(c.infeasible_steps > 0 for c in cells)} / {n_cells}"
            worst_f = max(cells, key=lambda c: c.infeasible_fraction)
            frac = f"{worst_f.infeasible_fraction:.3g} ({worst_f.x:.3g}, {worst_f.y:.3g})"
        else:
            infeasible = frac = "no QP"
        lines.append(
            f"| {method} | {infeasible} | {frac} | {unsafe} / {n_cells} | "
            f"{worst_b.min_b:.4g} ({worst_b.x:.3g}, {worst_b.y:.3g}) | {remark2} / {n_cells} |"
        )
    return "\n".join(lines) + "\n"
