"""A dynamic unicycle through several obstacles: the cost weight decides turn or brake.

State x = [px, py, theta, v] (m, m, rad, m/s), input u = [a, omega] (m/s^2, rad/s).
Each disc gives b_i = |p - c_i|^2 - r_i^2 of relative degree 2 (a enters b_i'' through
the heading, omega through v). The filter solves min 1/2 (u - u_nom)' W (u - u_nom) under
every disc's HOCBF row. With W = I the cheapest correction near a disc ahead is mostly
braking (the robot crawls up to the first disc); with W = diag(20, 0.2) braking costs
100 times more than turning, and the robot steers round the discs at speed.

    python examples/07_unicycle_weights.py [--out DIR]
"""

import argparse
from pathlib import Path

import casadi as ca
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import hocbf
from hocbf.plotting import plot_path, plot_trajectory, save

DISCS = [((2.0, 0.15), 0.5), ((3.6, -0.55), 0.45), ((4.4, 0.75), 0.45)]  # (centre [m], r [m])
GOAL, V_REF, DURATION = np.array([6.0, 0.0]), 1.0, 7.5  # [m], [m/s], [s]
WEIGHTS = {"W = I": np.eye(2), "W = diag(20, 0.2)": np.diag([20.0, 0.2])}


def unicycle() -> hocbf.ControlAffineSystem:
    f = lambda x: ca.vertcat(x[3] * ca.cos(x[2]), x[3] * ca.sin(x[2]), 0, 0)  # noqa: E731
    g = lambda x: ca.DM([[0, 0], [0, 0], [0, 1], [1, 0]])  # noqa: E731
    return hocbf.ControlAffineSystem(f, g, n_states=4, n_controls=2, name="unicycle")


def nominal(t, x):
    """Turn towards the goal and hold V_REF (slowing within 1 m of it), saturated."""
    d = GOAL - x[:2]
    heading = np.arctan2(d[1], d[0]) - x[2]
    turn = np.arctan2(np.sin(heading), np.cos(heading))
    a = 2.0 * (min(V_REF, np.hypot(*d)) - x[3])
    return np.clip([a, 3.0 * turn], [-1.0, -1.5], [1.0, 1.5])


def main(out: Path) -> None:
    system = unicycle()
    k = hocbf.Linear(2.0)
    barriers = [
        hocbf.HOCBF(
            system, lambda x, c=c, r=r: (x[0] - c[0]) ** 2 + (x[1] - c[1]) ** 2 - r**2,
            [k, k], name=f"disc{i}",
        )
        for i, (c, r) in enumerate(DISCS, 1)
    ]  # fmt: skip
    bounds = hocbf.InputBounds([-1.0, -1.5], [1.0, 1.5])
    x0 = np.array([0.0, 0.0, 0.0, V_REF])
    runs = {}
    for label, W in WEIGHTS.items():
        flt = hocbf.HOCBFFilter(system, barriers, bounds, weight=W)
        runs[label] = hocbf.simulate(system, nominal, flt, x0=x0, dt=0.02, duration=DURATION)
    runs["no filter"] = hocbf.simulate(system, nominal, None, x0=x0, dt=0.02, duration=DURATION)

    fig, (ax_path, ax_v) = plt.subplots(1, 2, figsize=(12, 4.5), layout="constrained")
    colors = {"W = I": "#0072B2", "W = diag(20, 0.2)": "#009E73", "no filter": "0.5"}
    for i, (label, traj) in enumerate(runs.items()):
        plot_path(traj, discs=DISCS if i == 0 else (), ax=ax_path, label=label, color=colors[label])
        ax_v.plot(traj.t, traj.x[:, 3], color=colors[label], label=label)
        b = min(traj.barrier_values(b).min() for b in barriers)
        arrive = np.flatnonzero(np.hypot(*(traj.x[:, :2] - GOAL).T) < 0.1)
        when = f"{traj.t[arrive[0]]:.1f} s" if arrive.size else "never"
        v_min = traj.x[:, 3].min()
        print(f"{label:18s} min b = {b:+.3f} m^2, min v = {v_min:.2f} m/s, at goal: {when}")
    ax_path.plot(*GOAL, "k*", ms=10, label="goal")
    handles, labels = ax_path.get_legend_handles_labels()  # one entry per run, not per marker
    keep = [i for i, name in enumerate(labels) if name not in ("start", "end")]
    ax_path.legend([handles[i] for i in keep], [labels[i] for i in keep], fontsize="small")
    ax_path.set(xlabel="x [m]", ylabel="y [m]", title="paths")
    ax_v.set(xlabel="t [s]", ylabel="v [m/s]", title="speed: braking against turning")
    ax_v.legend(fontsize="small")
    out.mkdir(parents=True, exist_ok=True)
    print(f"wrote {save(fig, out / '07_unicycle_weights.png')}")
    for label, name in (("W = I", "identity"), ("W = diag(20, 0.2)", "turn")):
        fig = plot_trajectory(
            runs[label], barriers, bounds, title=f"unicycle, {label}",
            state_labels=["x [m]", "y [m]", "theta [rad]", "v [m/s]"],
            input_labels=["a [m/s^2]", "omega [rad/s]"],
        )  # fmt: skip
        print(f"wrote {save(fig, out / f'07_unicycle_{name}_trajectory.png')}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples"))
    main(parser.parse_args().out)
