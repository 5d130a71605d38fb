"""A planar double integrator steers to a goal past a disc, with |u_i| <= 1 m/s^2.

The barrier b = |p - c|^2 - r^2 has relative degree 2; the plain HOCBF filter (paper QP 13)
keeps b >= 0 while the nominal PD controller alone would drive through the disc.

    python examples/01_double_integrator_disc.py [--out DIR]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import hocbf
from hocbf.models import disc_obstacle, double_integrator

CENTER, RADIUS, GOAL = np.array([1.0, 0.05]), 0.3, np.array([2.0, 0.0])


def nominal(t, x):
    """PD to the goal, saturated to the input box (m/s^2)."""
    return np.clip(4.0 * (GOAL - x[:2]) - 3.0 * x[2:], -1.0, 1.0)


def main(out: Path) -> None:
    system = double_integrator(2)
    barrier = hocbf.HOCBF(system, disc_obstacle(CENTER, RADIUS), [hocbf.Linear(2.0)] * 2)
    bounds = hocbf.InputBounds([-1.0, -1.0], [1.0, 1.0])
    flt = hocbf.HOCBFFilter(system, barrier, bounds)
    runs = {
        "HOCBF filter": hocbf.simulate(system, nominal, flt, x0=np.zeros(4), dt=0.01, duration=8),
        "nominal only": hocbf.simulate(system, nominal, None, x0=np.zeros(4), dt=0.01, duration=8),
    }
    fig, (ax_path, ax_b, ax_u) = plt.subplots(1, 3, figsize=(13, 4))
    ax_path.add_patch(plt.Circle(CENTER, RADIUS, color="tab:red", alpha=0.3, label="obstacle"))
    for label, traj in runs.items():
        b = np.array([barrier.value(x) for x in traj.x])
        ax_path.plot(traj.x[:, 0], traj.x[:, 1], label=label)
        ax_b.plot(traj.t, b, label=label)
        print(
            f"{label:13s} min b = {b.min():+.4f} m^2, "
            f"infeasible QPs = {traj.count(hocbf.QPStatus.INFEASIBLE)}"
        )
    traj = runs["HOCBF filter"]
    ax_u.step(traj.t[:-1], traj.u, where="post")
    ax_u.legend(["u_1", "u_2"])
    ax_path.plot(*GOAL, "k*", label="goal")
    ax_path.set(aspect="equal", xlabel="p_1 [m]", ylabel="p_2 [m]", title="path")
    ax_b.axhline(0.0, color="k", lw=0.8)
    ax_b.set(xlabel="t [s]", ylabel="b [m^2]", title="barrier value")
    ax_u.set(xlabel="t [s]", ylabel="u [m/s^2]", title="filtered input")
    ax_path.legend(loc="lower left", fontsize=7)
    ax_b.legend()
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "01_double_integrator_disc.png", dpi=120)
    print(f"wrote {out / '01_double_integrator_disc.png'}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples"))
    main(parser.parse_args().out)
