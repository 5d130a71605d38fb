"""The paper's case 1 closed loop, once in Python (`simulate`) and once compiled (`rollout`).

Both return the same `Trajectory`: `rollout` compiles PID + QP (55) + RK4 into one CasADi
Function run over the horizon in C, verifies every step's QP answer afterwards and hands
any step it cannot vouch for (infeasible QP, Remark 2) to the Python filter. The script
prints the largest state difference and the wall time of each: the compile (about 0.5 s)
pays off over long horizons and repeated runs.

    python examples/03_compiled_rollout.py [--out DIR]
"""

import argparse
import time
from pathlib import Path

import numpy as np

import hocbf
from hocbf.paper.scenarios.registry import get_scenario


def main(out: Path) -> None:
    sc = get_scenario("case1")
    args = dict(x0=sc.x0, dt=sc.dt, duration=sc.duration)
    controller, flt = sc.controller(), sc.safety_filter("proposed")
    runs = {}
    # the second rollout reuses the compiled loop built (and cached) by the first
    for name, loop, note in (
        ("simulate", hocbf.simulate, ""),
        ("rollout", hocbf.rollout, " (compile included)"),
        ("rollout", hocbf.rollout, " (compiled loop reused)"),
    ):
        started = time.perf_counter()
        runs[name] = loop(sc.arm.system, controller, flt, **args)
        wall = time.perf_counter() - started
        print(f"{name:9s} {runs[name].n_steps} steps in {wall:.3f} s{note}")
    gap = np.abs(runs["rollout"].x - runs["simulate"].x).max()
    same = [s.name for s in runs["rollout"].status] == [s.name for s in runs["simulate"].status]
    print(f"max |x_rollout - x_simulate| = {gap:.1e}; same statuses: {same}")
    meta = runs["rollout"].metadata["rollout"]
    print(f"steps done by the Python filter inside rollout: {meta['python_steps']}")
    out.mkdir(parents=True, exist_ok=True)
    path = runs["rollout"].save(out / "case1_rollout.npz")
    print(f"wrote {path}")
    if gap > 1e-8 or not same:
        raise SystemExit("rollout and simulate disagree")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("examples-out"))
    main(parser.parse_args().out)
