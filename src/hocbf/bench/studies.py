"""Whole-run measurements: rollouts, `hocbf reproduce`, peak memory, and cost scaling."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import hocbf
from hocbf.bench.timing import summary_us, time_calls
from hocbf.core.barrier import HOCBF
from hocbf.core.bounds import InputBounds
from hocbf.core.class_k import Linear
from hocbf.filters.driver import interpret
from hocbf.filters.feasibility_filter import FeasibilityGuaranteedFilter
from hocbf.filters.hocbf_filter import HOCBFFilter
from hocbf.filters.result import FilterResult
from hocbf.models import disc_obstacle, double_integrator
from hocbf.qp import solve_qp


def _env() -> dict[str, str]:
    """The environment of a child Python that imports this very hocbf."""
    src = str(Path(hocbf.__file__).resolve().parents[1])
    path = os.environ.get("PYTHONPATH", "")
    return dict(
        os.environ, PYTHONPATH=os.pathsep.join(p for p in (src, path) if p), MPLBACKEND="Agg"
    )


# --- rollouts ----------------------------------------------------------------------------

# Runs in a child process so that ru_maxrss is this rollout's peak alone.
_ROLLOUT = """
import json, resource, time
import numpy as np
import hocbf
from hocbf.paper.scenarios import get_scenario
sc = get_scenario("case1")
flt = sc.safety_filter("proposed")
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
rollout = getattr(hocbf, "rollout", None)
how = "hocbf.simulate"
t0 = time.perf_counter()
traj = None
if rollout is not None:
    try:
        traj = rollout(sc.arm.system, sc.controller(), flt, x0=sc.x0, dt=sc.dt, duration={H})
        how = "hocbf.rollout"
    except TypeError:
        traj = None
if traj is None:
    traj = hocbf.simulate(sc.arm.system, sc.controller(), flt, x0=sc.x0, dt=sc.dt, duration={H})
wall = time.perf_counter() - t0
wall -= float(traj.metadata.get("rollout", {{}}).get("build_s") or 0.0)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
arrays = [getattr(traj, k, None) for k in ("t", "x", "u", "u_nom", "status")]
arrays += list(getattr(traj, "info", {{}}).values())
nbytes = sum(a.nbytes for a in arrays if isinstance(a, np.ndarray))
steps = int(round({H} / sc.dt))
print(json.dumps({{"horizon_s": {H}, "steps": steps, "rollout": how, "wall_s": wall,
                  "per_step_us": 1e6 * wall / steps, "baseline_rss_mb": base / 1024,
                  "peak_rss_mb": peak / 1024, "trajectory_mb": nbytes / 2**20}}))
"""


class RolloutMemory:
    """Peak resident memory of the arm's case-1 rollout (proposed filter) over a horizon,
    measured in a child process started now; :meth:`result` waits for it."""

    def __init__(self, horizon_s: float) -> None:
        self._child = subprocess.Popen(
            [sys.executable, "-c", _ROLLOUT.format(H=horizon_s)],
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    def result(self, timeout: float = 1800) -> dict[str, Any]:
        stdout, stderr = self._child.communicate(timeout=timeout)
        if self._child.returncode != 0:
            return {"error": stderr.strip().splitlines()[-1] if stderr else "failed"}
        return json.loads(stdout.strip().splitlines()[-1])


def reproduce_wall() -> dict[str, Any]:
    """Wall time of ``hocbf reproduce`` into a temporary folder, in a child process."""
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        run = subprocess.run(
            [sys.executable, "-m", "hocbf.cli", "reproduce", "--out", out],
            env=_env(),
            capture_output=True,
            text=True,
            timeout=1800,
        )
        wall = time.perf_counter() - t0
    result: dict[str, Any] = {"total_s": wall, "returncode": run.returncode}
    if run.returncode != 0:
        result["error"] = run.stderr.strip().splitlines()[-1] if run.stderr else "failed"
    return result


def rollout_per_step(duration: float) -> list[dict[str, Any]]:
    """Closed-loop cost per step on the arm's case 1: ``hocbf.simulate`` unfiltered and
    with QP (55), and the compiled ``hocbf.rollout`` with QP (55) where it exists."""
    from hocbf.paper.scenarios import get_scenario

    sc = get_scenario("case1")
    runs = [("hocbf.simulate", hocbf.simulate, "unfiltered")]
    runs.append(("hocbf.simulate", hocbf.simulate, "proposed"))
    rollout = getattr(hocbf, "rollout", None)
    if rollout is not None:
        runs.append(("hocbf.rollout", rollout, "proposed"))
        runs.append(("hocbf.rollout", rollout, "no_feasibility_constraint"))  # issue 10
    rows = []
    for name, loop, method in runs:
        flt, controller = sc.safety_filter(method), sc.controller()
        first_s = None
        if name == "hocbf.rollout":
            # the first call builds (and JIT-compiles) the loop for these objects; the
            # timed call below reuses it, as repeated runs and long horizons do
            t0 = time.perf_counter()
            loop(sc.arm.system, controller, flt, x0=sc.x0, dt=sc.dt, duration=duration)
            first_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        traj = loop(sc.arm.system, controller, flt, x0=sc.x0, dt=sc.dt, duration=duration)
        wall = time.perf_counter() - t0
        row: dict[str, Any] = {
            "rollout": name,
            "method": method,
            "steps": traj.n_steps,
            "per_step_us": 1e6 * wall / traj.n_steps,
            "first_call_s": first_s,
        }
        solve = traj.info.get("solve_s")
        if name == "hocbf.simulate" and solve is not None and np.isfinite(solve).any():
            row["filter_median_us"] = float(1e6 * np.nanmedian(solve))
        rows.append(row)
    return rows


def type2_overlap_steps(n: int) -> dict[str, Any]:
    """The paper's Type-2 filter (case 2, QP 60) at n seeded states where both activation
    sets hold and the joint QP is feasible (issue 10: <= 15 us median, p99 <= 40 us)."""
    from hocbf.paper.scenarios import get_scenario
    from hocbf.qp import QPStatus

    flt = get_scenario("case2").safety_filter("proposed")
    rng = np.random.default_rng(0)
    states: list[tuple[np.ndarray, np.ndarray]] = []
    tried = 0
    while len(states) < n and tried < 200 * n:
        tried += 1
        q = rng.uniform([-0.2, -0.6, 0.0], [1.2, 0.6, 1.6])
        x, u = np.r_[q, rng.normal(scale=2.0, size=3)], rng.uniform(-1, 1, 3)
        res = flt.solve(0.0, x, u)
        if res.status is QPStatus.OVERLAP and res.info["qp_status"] is QPStatus.OPTIMAL:
            states.append((x, u))
    times, _ = time_calls(flt.solve, [(0.0, x, u) for x, u in states])
    return {"states": len(states), "tried": tried, **summary_us(times)}


# --- scaling -----------------------------------------------------------------------------


def ring_barriers(n: int) -> tuple[Any, list[HOCBF]]:
    """A planar double integrator with n discs of radius 0.2 on a ring of radius 3 m."""
    system = double_integrator(2)
    angles = 2 * math.pi * np.arange(n) / n
    barriers = [
        HOCBF(
            system,
            disc_obstacle((3 * math.cos(a), 3 * math.sin(a)), 0.2),
            [Linear(2.0), Linear(3.0)],
            f"disc{i}",
        )
        for i, a in enumerate(angles)
    ]
    return system, barriers


def scaling_rows(counts: tuple[int, ...], n_samples: int) -> list[dict[str, Any]]:
    """Per-step cost of QP (13) with 1..50 HOCBF rows: compiled path and general path."""
    rng = np.random.default_rng(3)
    box = InputBounds([-2.0, -2.0], [2.0, 2.0])
    rows = []
    for n in counts:
        system, barriers = ring_barriers(n)
        t0 = time.perf_counter()
        flt = HOCBFFilter(system, barriers, box)
        build = time.perf_counter() - t0
        args = [
            (
                0.0,
                np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 2)]),
                rng.uniform(-2, 2, 2),
            )
            for _ in range(n_samples)
        ]
        fast, _ = time_calls(flt.solve, args)

        def general(t, x, u, flt=flt):
            qp = flt.build_qp(t, x, u)
            return FilterResult(*interpret(qp, solve_qp(qp, "daqp"), flt.on_infeasible, {}), {})

        slow, _ = time_calls(general, args[: max(20, n_samples // 10)])
        rows.append(
            {
                "rows": n,
                "build_s": build,
                **summary_us(fast),
                "general_median_us": summary_us(slow)["median_us"],
            }
        )
    return rows


def scaling_horizon(durations: tuple[float, ...]) -> list[dict[str, Any]]:
    """Closed-loop cost and trajectory size over the horizon: ``hocbf.simulate`` on the
    double integrator with QP (20), and ``hocbf.rollout`` (where it exists) on the arm's
    case 1 with QP (55), whose PID it can compile."""
    from hocbf.paper.scenarios import get_scenario

    system, barriers = ring_barriers(1)
    box = InputBounds([-2.0, -2.0], [2.0, 2.0])
    flt = FeasibilityGuaranteedFilter(system, barriers[0], box)
    goal = np.array([4.0, 0.0])  # through the disc at (3, 0)

    def controller(t, x):
        return np.clip(2.0 * (goal - x[:2]) - 2.5 * x[2:], -2.0, 2.0)

    def di(duration: float):
        return hocbf.simulate(
            system, controller, flt, x0=[0.0, 0.05, 0.0, 0.0], dt=1e-3, duration=duration
        )

    runs = [("hocbf.simulate", "double integrator, QP 20", di)]
    rollout = getattr(hocbf, "rollout", None)
    if rollout is not None:
        sc = get_scenario("case1")
        arm_filter = sc.safety_filter("proposed")

        def arm(duration: float):
            return rollout(
                sc.arm.system, sc.controller(), arm_filter, x0=sc.x0, dt=sc.dt, duration=duration
            )

        runs.append(("hocbf.rollout", "arm case 1, QP 55", arm))
    rows = []
    for loop, problem, run in runs:
        run(min(durations))  # warm-up: the compiled loop is built once, then reused
        for duration in durations:
            t0 = time.perf_counter()
            traj = run(duration)
            wall = time.perf_counter() - t0
            arrays = [traj.t, traj.x, traj.u, traj.u_nom, traj.status, *traj.info.values()]
            nbytes = sum(a.nbytes for a in arrays if isinstance(a, np.ndarray))
            rows.append(
                {
                    "loop": loop,
                    "problem": problem,
                    "duration_s": duration,
                    "steps": traj.n_steps,
                    "wall_s": wall,
                    "per_step_us": 1e6 * wall / traj.n_steps,
                    "trajectory_mb": nbytes / 2**20,
                }
            )
    return rows
