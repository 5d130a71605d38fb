"""The fixed cost of one ``hocbf.rollout`` call: the intercept of its time against steps.

    python -m hocbf.bench.rollout_cost [--rounds 5] [--json FILE]

For each setup, compiled rollouts of 100, 1000 and 4000 steps are timed in rounds (each
round a few calls at every horizon, so a burst of outside load spreads over all); the
least-squares line through the median times (per horizon, the best round's median)
gives the fixed cost per call (its intercept [us]) and the cost per step (its slope).
Every step of a setup does the same work, so the line is straight: the 3-DOF arm holds
its start pose under the paper's QP (55) (case 1's filter), the double integrator sits
at the origin under QP (13). The line is fitted to the wall time and to the thread's
CPU time: on a core shared with other processes a call is often descheduled for a
whole time slice (4 ms here), which the wall time counts and the CPU time does not; on
a quiet machine the two agree. The paper's case 1 itself (the arm moving) is timed at
100 steps, its fixed part read directly: the wall time less the C loop's own
(``info["solve_s"]`` summed).

Only the public API is used, so the file also times another checkout of hocbf (run it
as a script with that checkout first on the path, side by side with this one).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

import hocbf
from hocbf.controllers import PID, Compilable, QuinticReference
from hocbf.models import disc_obstacle, double_integrator

STEPS = (100, 1000, 4000)
FIXED_TARGET_US = 300.0  # issue 22: a 100-step rollout's fixed cost
# calls per horizon and round: about the same time at each horizon
CALLS = {100: 21, 1000: 7, 4000: 3}


def arm_holding() -> tuple[Any, ...]:
    """Case 1's arm, filter (QP 55), gains and bounds, the PID holding the start pose."""
    from hocbf.paper.scenarios import get_scenario

    sc = get_scenario("case1")
    q0 = tuple(float(v) for v in sc.x0[:3])
    ctrl = PID(QuinticReference(q0, q0, 1.0), bounds=sc.bounds(), **sc.pid_gains)
    return sc.arm.system, ctrl, sc.safety_filter("proposed"), sc.x0, sc.dt


def double_integrator_at_rest() -> tuple[Any, ...]:
    """A planar double integrator at the origin, one disc ahead (QP 13), a PD to the origin."""
    system = double_integrator(2)
    barrier = hocbf.HOCBF(
        system, disc_obstacle((1.0, 0.0), 0.4), [hocbf.Linear(2.0), hocbf.Linear(3.0)]
    )
    flt = hocbf.HOCBFFilter(system, barrier, hocbf.InputBounds([-2.0, -2.0], [2.0, 2.0]))

    def pd(t: Any, x: Any) -> Any:
        return ca.fmin(ca.fmax(-4.0 * x[:2] - 3.0 * x[2:], -2.0), 2.0)

    return system, Compilable(pd, 4, 2), flt, np.zeros(4), 1e-3


SETUPS: dict[str, Callable[[], tuple[Any, ...]]] = {
    "arm QP (55), holding its start pose": arm_holding,
    "double integrator QP (13), at rest": double_integrator_at_rest,
}


def fixed_cost(
    name: str, make: Callable[[], tuple[Any, ...]], rounds: int, steps: tuple[int, ...] = STEPS
) -> dict[str, Any]:
    """Median wall time [us] at each horizon in ``steps`` and the line through them."""
    system, ctrl, flt, x0, dt = make()

    def run(n: int) -> Any:
        return hocbf.rollout(system, ctrl, flt, x0=x0, dt=dt, duration=n * dt, compile="jit")

    first = run(max(steps))  # builds the loop; the timed calls reuse it
    meta = first.metadata["rollout"]
    clocks = {"wall": time.perf_counter_ns, "cpu": time.thread_time_ns}
    best = {(c, n): np.inf for c in clocks for n in steps}
    for _ in range(rounds):
        for n in steps:
            times: dict[str, list[float]] = {c: [] for c in clocks}
            for _ in range(CALLS.get(n, 3)):
                w0, c0 = time.perf_counter_ns(), time.thread_time_ns()
                run(n)
                c1, w1 = time.thread_time_ns(), time.perf_counter_ns()
                times["wall"].append((w1 - w0) / 1e3)
                times["cpu"].append((c1 - c0) / 1e3)
            for c in clocks:
                best[c, n] = min(best[c, n], float(np.median(times[c])))
    row: dict[str, Any] = {
        "setup": name,
        "jit": bool(meta["jit"]),
        "python_steps": int(meta["python_steps"]),
        "steps": list(steps),
    }
    for c, prefix in (("wall", ""), ("cpu", "cpu_")):
        medians = [best[c, n] for n in steps]
        slope, intercept = np.polyfit(steps, medians, 1)
        row |= {f"{prefix}median_us": medians, f"{prefix}fixed_us": float(intercept),
                f"{prefix}per_step_us": float(slope)}  # fmt: skip
    return row


def case1_direct(calls: int, steps: int = 100) -> dict[str, Any]:
    """The paper's case 1 at ``steps`` steps: median wall time and, per call, wall less
    the C loop's time (``solve_s`` summed over the steps), median [us]."""
    from hocbf.paper.scenarios import get_scenario

    sc = get_scenario("case1")
    system, ctrl, flt = sc.arm.system, sc.controller(), sc.safety_filter("proposed")
    kwargs = dict(x0=sc.x0, dt=sc.dt, duration=steps * sc.dt, compile="jit")
    hocbf.rollout(system, ctrl, flt, **kwargs)
    walls, fixed = [], []
    for _ in range(calls):
        t0 = time.perf_counter_ns()
        traj = hocbf.rollout(system, ctrl, flt, **kwargs)
        wall = (time.perf_counter_ns() - t0) / 1e3
        walls.append(wall)
        fixed.append(wall - 1e6 * float(np.sum(traj.info["solve_s"])))
    return {
        "setup": f"arm case 1 (paper run), {steps} steps",
        "steps": steps,
        "median_us": float(np.median(walls)),
        "outside_loop_us": float(np.median(fixed)),
    }


def rows(quick: bool = False) -> dict[str, Any]:
    """Every setup's line and case 1's direct reading (``quick``: one short round)."""
    rounds = 1 if quick else 5
    steps = (10, 50, 100) if quick else STEPS
    lines = [fixed_cost(name, make, rounds, steps) for name, make in SETUPS.items()]
    return {"lines": lines, "case1": case1_direct(10 if quick else 200)}


def targets(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Issue 22: each setup's fixed cost per call at most FIXED_TARGET_US (wall time and,
    immune to other processes' time slices, CPU time)."""
    return [
        {"case": f"hocbf.rollout fixed cost per call ({clock}), {r['setup']}",
         "statistic": key, "value_us": r[key], "limit_us": FIXED_TARGET_US,
         "met": bool(r[key] <= FIXED_TARGET_US)}
        for r in result["lines"]
        for clock, key in (("wall", "fixed_us"), ("CPU", "cpu_fixed_us"))
    ]  # fmt: skip


def report(result: dict[str, Any]) -> str:
    """The lines and case 1's reading as text."""
    out = "rollout fixed cost per call (intercept of median time against steps):\n"
    for r in result["lines"]:
        for clock, p in (("wall", ""), ("cpu", "cpu_")):
            pairs = zip(r["steps"], r[f"{p}median_us"], strict=True)
            medians = ", ".join(f"{n}: {m:.0f}" for n, m in pairs)
            out += (
                f"  {r['setup']} ({clock}): medians [us] {medians}; fixed "
                f"{r[f'{p}fixed_us']:.0f} us (target {FIXED_TARGET_US:.0f}), "
                f"{r[f'{p}per_step_us']:.2f} us per step\n"
            )
    c = result["case1"]
    out += (
        f"  {c['setup']}: median {c['median_us']:.0f} us, of which outside the C loop "
        f"{c['outside_loop_us']:.0f} us\n"
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--json", help="write the result as JSON to this file")
    args = parser.parse_args()
    lines = [fixed_cost(name, make, args.rounds) for name, make in SETUPS.items()]
    result = {"hocbf": hocbf.__file__, "lines": lines, "case1": case1_direct(200)}
    print(report(result), end="")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f)


if __name__ == "__main__":
    main()
