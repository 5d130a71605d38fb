"""Per-step time of hocbf.rollout (JIT and virtual machine) against hocbf.simulate.

    python -m benchmarks.rollout [--repeats 5] [--scenarios case1 case2] [--batch 8]
    python -m benchmarks.rollout --survey     # every scenario x method against simulate

For each scenario (method "proposed", full horizon): the build time of the compiled step
(JIT: code generation + gcc -O2; VM: graph construction), the median over repeats of the
rollout's wall time per step (metadata["wall_s"] / N, reading the steps' verdicts
included), one simulate run for reference, and rollout_batch's time per step and run over
``--batch`` perturbed initial states. Run on a quiet machine: numbers are medians.

``--survey`` runs every registered scenario and method over its full horizon with both
rollout and simulate and prints, per run, the largest state difference, whether the
statuses agree, the certified-infeasible counts, and how many steps the rollout handed to
the Python path (and why).
"""

import argparse
import time

import numpy as np

import hocbf
from hocbf.paper.scenarios.registry import get_scenario
from hocbf.sim import rollout as rollout_module


def per_step_us(traj: hocbf.Trajectory) -> float:
    return 1e6 * traj.metadata["wall_s"] / traj.n_steps


def bench(name: str, repeats: int, batch: int, threads: int) -> None:
    sc = get_scenario(name)
    system, kwargs = sc.arm.system, dict(dt=sc.dt, duration=sc.duration)
    ctrl, flt = sc.controller(), sc.safety_filter("proposed")
    for mode in ("jit", "vm"):
        rollout_module._CACHE.clear()  # count the build once per mode
        started = time.perf_counter()
        first = hocbf.rollout(system, ctrl, flt, x0=sc.x0, compile=mode, **kwargs)
        first_call = time.perf_counter() - started
        times = [per_step_us(first)]
        for _ in range(repeats - 1):
            times.append(
                per_step_us(hocbf.rollout(system, ctrl, flt, x0=sc.x0, compile=mode, **kwargs))
            )
        meta = first.metadata["rollout"]
        print(
            f"{name:6s} rollout {mode:3s}: build {meta['build_s']:.2f} s, first call "
            f"{first_call:.2f} s, median {np.median(times):6.2f} us/step "
            f"(min {min(times):.2f}), python steps {meta['python_steps']}"
        )
    slow = hocbf.simulate(system, sc.controller(), sc.safety_filter("proposed"), x0=sc.x0, **kwargs)
    print(f"{name:6s} simulate   : {per_step_us(slow):6.1f} us/step")
    rng = np.random.default_rng(0)
    x0s = sc.x0 + np.hstack([rng.normal(0, 0.02, (batch, 3)), rng.normal(0, 0.05, (batch, 3))])
    for call in ("first call", "again"):  # the first call also builds the batch Function
        started = time.perf_counter()
        runs = hocbf.rollout_batch(system, ctrl, flt, x0s, threads=threads, **kwargs)
        wall = time.perf_counter() - started
        n_steps = runs[0].n_steps
        print(
            f"{name:6s} rollout_batch ({batch} runs, {threads} threads, jit, {call}): "
            f"{1e6 * wall / (batch * n_steps):6.2f} us per step and run, total {wall:.2f} s "
            f"(python steps {sum(r.metadata['rollout']['python_steps'] for r in runs)})"
        )


def survey() -> None:
    from hocbf.paper.scenarios.arm import METHODS
    from hocbf.paper.scenarios.registry import SCENARIOS

    for name, sc in SCENARIOS.items():
        for method in METHODS:
            kwargs = dict(x0=sc.x0, dt=sc.dt, duration=sc.duration)
            fast = hocbf.rollout(sc.arm.system, sc.controller(), sc.safety_filter(method), **kwargs)
            slow = hocbf.simulate(
                sc.arm.system, sc.controller(), sc.safety_filter(method), **kwargs
            )
            same = all(a is b for a, b in zip(fast.status, slow.status, strict=True))
            infeasible = hocbf.QPStatus.INFEASIBLE
            meta = fast.metadata["rollout"]
            reasons = {k: v for k, v in meta["python_reasons"].items() if v}
            print(
                f"{name:24s} {method:26s} max|dx| {np.abs(fast.x - slow.x).max():.1e} "
                f"statuses {'same' if same else 'DIFFER'} infeasible "
                f"{fast.count(infeasible)}/{slow.count(infeasible)} python steps "
                f"{meta['python_steps']} {reasons} "
                f"us/step {per_step_us(fast):.1f} vs {per_step_us(slow):.1f}",
                flush=True,
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--scenarios", nargs="+", default=["case1", "case2"])
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--survey", action="store_true")
    args = parser.parse_args()
    if args.survey:
        survey()
        return
    for name in args.scenarios:
        bench(name, args.repeats, args.batch, args.threads)


if __name__ == "__main__":
    main()
