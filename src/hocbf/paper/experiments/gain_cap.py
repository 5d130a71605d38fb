"""The sampled-data cap k_F dt <= c on the arm's single-obstacle scenarios.

    python -m hocbf.paper.experiments.gain_cap [--c 0.5]

Per scenario and gain rule, with and without the cap: certified-infeasible QPs, min b,
k_F max, steps the cap cut k_F, steps it gave up the current-step guarantee, b_F zero
crossings, and the worst one-step ratio b_F(k+1) / b_F(k) over steps with b_F(k) > 0.
"""

import argparse
import dataclasses

import numpy as np

from hocbf import EnergyBarrier, FeasibilityGuaranteedFilter, Linear
from hocbf.paper.scenarios import get_scenario
from hocbf.paper.scenarios.runner import measure
from hocbf.sim.simulate import simulate

SCENARIOS = ("case1", "stress_moving_start", "stress_moving_start_ae5")


def run(name: str, k_F_method: str, cap: tuple | None) -> dict:
    sc = dataclasses.replace(get_scenario(name), compile="vm")
    (bar,), (p,) = sc.position_barriers, sc.barriers
    flt = FeasibilityGuaranteedFilter(
        sc.arm.system, EnergyBarrier(bar, p.alpha_e, Linear(1.0)), sc.bounds(), k_F0=p.k_F0,
        alpha_F=Linear(1.0), compile="vm", k_F_method=k_F_method, k_F_cap=cap,
    )  # fmt: skip
    traj = simulate(sc.arm.system, sc.controller(), flt, x0=sc.x0, dt=sc.dt, duration=sc.duration)
    m = measure(sc, "capped", traj).metrics
    info = traj.info
    b_F = np.asarray(info["b_F"], dtype=float)
    pos = b_F[:-1] > 0
    out = {
        "infeasible": m["infeasible_qps"], "min_b": round(min(m["min_b"]), 5),
        "k_F_max": round(float(np.nanmax(info["k_F"])), 3),
        "b_F_crossings": int(np.sum(pos & (b_F[1:] <= 0))),
        "worst_b_F_ratio": round(float(np.min(b_F[1:][pos] / b_F[:-1][pos])), 4),
    }  # fmt: skip
    if cap is not None:
        out["capped"] = int(np.sum(info["k_F_capped"]))
        out["gave_up"] = int(np.sum(info["cap_gave_up"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--c", type=float, default=0.5)
    args = ap.parse_args()
    for name in SCENARIOS:
        dt = get_scenario(name).dt
        for method in ("paper", "exact"):
            for cap in (None, (dt, args.c)):
                print(name, method, cap, run(name, method, cap), flush=True)


if __name__ == "__main__":
    main()
