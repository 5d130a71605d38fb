"""A 7-DOF Panda from a URDF tracks a reference past a sphere under torque limits, QP (55).

The arm (tests/robots/data/panda7.urdf, Franka's published inertial parameters) follows a
joint-space reference whose tool path runs through a sphere of radius 0.08 m. The
nominal controller is a PD law with gravity compensation, saturated to the box (the
paper's Theorem 3 assumes u_nom inside U). The safety filter is the paper's QP (55):
the tool-vs-sphere HOCBF row (relative degree 2) plus the feasibility row of the
energy barrier b_D = -1/2 qd' M qd + alpha_e b (EnergyBarrier +
FeasibilityGuaranteedFilter), with gravity in the dynamics, under torque limits of 40 %
of the URDF's efforts (34.8 N m and 4.8 N m). Figures: joint torques against their
limits, b(t), b_F(t) and k_F(t).

Needs the extra hocbf[urdf]. Runs in about 10 s (CasADi's VM, no C compile); --animate
adds a 3-D animation of both runs (GIF, about 20 s more).

    python examples/05_urdf_arm.py [--out DIR] [--animate]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import hocbf
from hocbf.robots import Manipulator, Point, sphere_barriers

URDF = Path(__file__).resolve().parents[1] / "tests" / "robots" / "data" / "panda7.urdf"
Q_A = np.array([-0.6, -0.3, 0.0, -2.2, 0.0, 1.9, 0.8])  # rad
Q_B = np.array([0.6, -0.3, 0.0, -2.2, 0.0, 1.9, 0.8])
T_MOVE, DURATION, DT = 2.0, 2.5, 1e-3  # s
KP = np.array([60.0, 60.0, 60.0, 60.0, 15.0, 15.0, 15.0])  # N m / rad
KD = np.array([12.0, 12.0, 12.0, 12.0, 2.0, 2.0, 2.0])  # N m s / rad
RADIUS = 0.08  # m


def reference(t: float) -> tuple[np.ndarray, np.ndarray]:
    """Smooth (cosine) move from Q_A to Q_B over T_MOVE seconds: q_ref, qd_ref."""
    s = min(max(t / T_MOVE, 0.0), 1.0)
    w = 0.5 - 0.5 * np.cos(np.pi * s)
    wd = 0.5 * np.pi / T_MOVE * np.sin(np.pi * s) if t < T_MOVE else 0.0
    return Q_A + w * (Q_B - Q_A), wd * (Q_B - Q_A)


CHAIN = [f"panda_link{i}" for i in range(9)] + ["panda_tcp"]


def animate(robot, runs, center, out: Path) -> None:
    """3-D stick figures of both runs (link origins) and the sphere, every 50 ms."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="3d")
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
    ax.plot_wireframe(
        center[0] + RADIUS * np.cos(u) * np.sin(v),
        center[1] + RADIUS * np.sin(u) * np.sin(v),
        center[2] + RADIUS * np.cos(v),
        color="tab:red",
        lw=0.4,
    )
    lines = {k: ax.plot([], [], [], "o-", ms=3, label=k)[0] for k in runs}
    ax.set(xlim=(-0.2, 0.8), ylim=(-0.5, 0.5), zlim=(0.0, 1.0), xlabel="x [m]", ylabel="y [m]")
    ax.legend(loc="upper left", fontsize=8)
    steps = range(0, len(next(iter(runs.values())).t), 50)

    def draw(k):
        for label, tr in runs.items():
            pts = np.array([robot.frame_position(f, tr.x[k, :7]) for f in CHAIN])
            lines[label].set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        ax.set_title(f"t = {k * DT:.2f} s")
        return list(lines.values())

    FuncAnimation(fig, draw, frames=steps).save(
        out / "05_urdf_arm.gif", writer=PillowWriter(fps=20)
    )
    print(f"wrote {out / '05_urdf_arm.gif'}")


def main(out: Path, with_animation: bool = False) -> None:
    robot = Manipulator.from_urdf(URDF)
    system = robot.system
    lo, hi = (0.4 * v for v in robot.bounds.at(0.0))
    bounds = hocbf.InputBounds(lo, hi)
    # the sphere sits on the reference's tool path, halfway
    center = robot.frame_position("panda_tcp", reference(T_MOVE / 2)[0])
    (h,) = sphere_barriers(robot, [Point("panda_tcp")], center, RADIUS)
    row = hocbf.HOCBF(system, h, [hocbf.Linear(8.0), hocbf.Linear(8.0)], name="sphere")
    path = np.array([reference(t)[0] for t in np.linspace(0.0, T_MOVE, 21)])
    # alpha_e in J / m^2; the box is checked to hold the arm still along the reference
    energy = hocbf.EnergyBarrier(
        row, alpha_e=20.0, bounds=bounds, rest_states=path, closed_form=True
    )
    flt = hocbf.FeasibilityGuaranteedFilter(system, energy, bounds, k_F0=1.0, compile="vm")

    def nominal(t, x):
        q_ref, qd_ref = reference(t)
        u = system.gravity_force(x[:7]) + KP * (q_ref - x[:7]) + KD * (qd_ref - x[7:])
        return np.clip(u, lo, hi)

    x0 = np.r_[Q_A, np.zeros(7)]
    runs = {
        "unfiltered": hocbf.simulate(system, nominal, None, x0=x0, dt=DT, duration=DURATION),
        "QP (55)": hocbf.simulate(system, nominal, flt, x0=x0, dt=DT, duration=DURATION),
    }
    b = {k: np.array([row.value(x) for x in tr.x]) for k, tr in runs.items()}
    for label, tr in runs.items():
        bad = tr.count(hocbf.QPStatus.INFEASIBLE)
        print(
            f"{label:10s} min b = {b[label].min():+.4f} m^2, infeasible QPs = {bad}, "
            f"max |u| / limit = {np.max(np.abs(tr.u) / hi):.3f}"
        )
    tr = runs["QP (55)"]
    print(
        f"QP (55): min b_F = {tr.info['b_F'].min():+.3g}, max k_F = {tr.info['k_F'].max():.3g}, "
        f"median solve {1e6 * np.median(tr.info['solve_s']):.0f} us"
    )

    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    ax = axes[0, 0]
    for i in range(7):
        (line,) = ax.plot(tr.t[:-1], tr.u[:, i] / hi[i], lw=1, label=f"joint {i + 1}")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.axhline(-1.0, color="k", lw=0.8)
    ax.set(xlabel="t [s]", ylabel="u_i / u_max_i", title="joint torques (QP 55) against limits")
    ax.legend(fontsize=7, ncol=2)
    ax = axes[0, 1]
    for label in runs:
        ax.plot(runs[label].t, b[label], label=label)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set(xlabel="t [s]", ylabel="b [m^2]", title="tool vs sphere: b = |p - c|^2 - r^2")
    ax.legend(fontsize=8)
    axes[1, 0].plot(tr.t[:-1], tr.info["b_F"])
    axes[1, 0].set(xlabel="t [s]", ylabel="b_F", title="feasibility constraint b_F")
    axes[1, 1].semilogy(tr.t[:-1], np.maximum(tr.info["k_F"], 1e-3))
    axes[1, 1].set(xlabel="t [s]", ylabel="k_F (log)", title="adaptive gain k_F (QP 22)")
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "05_urdf_arm.png", dpi=110)
    print(f"wrote {out / '05_urdf_arm.png'}")
    if with_animation:
        animate(robot, runs, center, out)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples"))
    parser.add_argument("--animate", action="store_true", help="also write a 3-D GIF")
    args = parser.parse_args()
    main(args.out, args.animate)
