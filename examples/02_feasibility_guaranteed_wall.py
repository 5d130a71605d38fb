"""A 1-D double integrator rushes at a wall with |u| <= 1 m/s^2: QP (13) against QP (20).

The wall is b = 1 - p >= 0 (relative degree 2). Started at 1.3 m/s from p = 0 (braking at
1 m/s^2 needs 0.85 m), the plain HOCBF-QP reaches states where its row and the input box have
no common point and crosses the wall; the feasibility-guaranteed filter (b_F with the
adaptive k_F of Theorem 1) brakes in time. Measured: plain 1199 certified-infeasible QPs and
min b = -0.069 m; feasibility-guaranteed 0 and min b = +0.0013 m.

    python examples/02_feasibility_guaranteed_wall.py [--out DIR]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import hocbf
from hocbf.models import double_integrator


def main(out: Path) -> None:
    system = double_integrator(1)
    wall = hocbf.HOCBF(system, lambda x: 1.0 - x[0], [hocbf.Linear(3.0), hocbf.Linear(3.0)])
    bounds = hocbf.InputBounds([-1.0], [1.0])
    filters = {
        "plain HOCBF-QP (13)": hocbf.HOCBFFilter(system, wall, bounds),
        "feasibility-guaranteed QP (20)": hocbf.FeasibilityGuaranteedFilter(
            system, wall, bounds, k_F0=1.0
        ),
    }
    fig, (ax_b, ax_u) = plt.subplots(1, 2, figsize=(11, 4))
    for label, flt in filters.items():
        traj = hocbf.simulate(system, lambda t, x: [0.5], flt, x0=[0.0, 1.3], dt=1e-3, duration=3.0)
        b = 1.0 - traj.x[:, 0]
        bad = traj.count(hocbf.QPStatus.INFEASIBLE)
        print(f"{label:32s} min b = {b.min():+.4f} m, certified-infeasible QPs = {bad}")
        ax_b.plot(traj.t, b, label=f"{label} ({bad} infeasible)")
        ax_u.plot(traj.t[:-1], traj.u[:, 0], label=label)
    ax_b.axhline(0.0, color="k", lw=0.8)
    ax_b.set(xlabel="t [s]", ylabel="b = 1 - p [m]", title="distance to the wall")
    ax_u.set(xlabel="t [s]", ylabel="u [m/s^2]", title="filtered input (bound 1)")
    ax_b.legend(fontsize=8)
    ax_u.legend(fontsize=8)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "02_feasibility_guaranteed_wall.png", dpi=120)
    print(f"wrote {out / '02_feasibility_guaranteed_wall.png'}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples"))
    main(parser.parse_args().out)
