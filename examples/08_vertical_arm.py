"""A vertical 2-link arm under gravity: joint limits, tight torques and the energy barrier.

Two 0.5 m links with 0.5 kg point masses at their ends swing in the vertical plane
(q1 from the horizontal, q2 relative to link 1, rad). The holding torque reaches
7.36 N m at the shoulder and 2.45 N m at the elbow; the box is |u| <= (9.5, 3.5) N m,
about 1.3 times that. The nominal controller (gravity compensation + PD, saturated)
swings the arm from q = (0.6, 0) down to q_d = (-0.45, 0.8) and overshoots past the
shoulder's lower limit q1 >= -0.6 rad; the elbow must stay in |q2| <= 1.2 rad.

Filters, all on the same three joint-limit barriers (relative degree 2):

* ``HOCBFFilter``: the plain QP (13);
* ``FeasibilityGuaranteedFilter`` on the barriers: QP (20), b_F from each limit (eq. 18);
* ``FeasibilityGuaranteedFilter`` on :class:`hocbf.EnergyBarrier` s: QP (55), b_F from
  b_D = -1/2 q'^T M q' + alpha_e b. The theory needs M' - 2C skew (C from Christoffel
  symbols), full actuation (B = I) and a box that can hold the arm still; the
  EnergyBarrier checks all three at construction and this script prints the first two.

Measured here: every filter keeps the limits with no infeasible QP. QP (55) is the most
conservative (the elbow ends 1.5 rad short of its reference) and depends on alpha_e: with
alpha_e = 2 instead of 10 it met 297 certified-infeasible QPs (min b = -0.000 rad), the
arm coming to rest at two limits at once, where L_g b_D = -q'^T B vanishes.

    python examples/08_vertical_arm.py [--out DIR]
"""

import argparse
from pathlib import Path

import casadi as ca
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import hocbf
from hocbf.plotting import plot_trajectory, save

L, MASS, G0 = 0.5, 0.5, 9.81  # link length [m], point mass [kg], gravity [m/s^2]
U_MAX = np.array([9.5, 3.5])  # [N m]
Q1_MIN, Q2_LIMIT = -0.6, 1.2  # [rad]
Q_REF, KP, KD = np.array([-0.45, 0.8]), np.array([40.0, 8.0]), np.array([1.5, 1.5])
ALPHA_E = 10.0  # alpha_e of the energy barrier [J / rad]


def vertical_arm() -> hocbf.EulerLagrangeSystem:
    def mass(q):
        c2 = ca.cos(q[1])
        m11 = MASS * L**2 * (3 + 2 * c2)
        m12 = MASS * L**2 * (1 + c2)
        return ca.vertcat(ca.horzcat(m11, m12), ca.horzcat(m12, MASS * L**2))

    def potential(q):  # heights of the two masses times m g [J]
        return MASS * G0 * L * (2 * ca.sin(q[0]) + ca.sin(q[0] + q[1]))

    # coriolis=None: C from the Christoffel symbols of M, so M' - 2C is skew
    return hocbf.EulerLagrangeSystem(mass, None, 2, name="vertical_arm", potential=potential)


def main(out: Path) -> None:
    arm = vertical_arm()
    bounds = hocbf.InputBounds(-U_MAX, U_MAX)
    k = [hocbf.Linear(2.0)] * 2
    limits = [
        hocbf.HOCBF(arm, lambda x: x[0] - Q1_MIN, k, name="shoulder_min"),
        hocbf.HOCBF(arm, lambda x: Q2_LIMIT - x[1], k, name="elbow_max"),
        hocbf.HOCBF(arm, lambda x: x[1] + Q2_LIMIT, k, name="elbow_min"),
    ]

    def nominal(t, x):
        """Gravity compensation + PD to Q_REF [N m], saturated to the box."""
        u = arm.gravity_force(x[:2]) + KP * (Q_REF - x[:2]) - KD * x[2:]
        return np.clip(u, -U_MAX, U_MAX)

    samples = np.random.default_rng(0).standard_normal((8, 4))
    print(
        f"energy barrier conditions: skew defect of M' - 2C = {arm.skew_defect(samples):.1e}, "
        f"rank B = {arm.actuation_rank(samples)} of {arm.n_dof}"
    )
    energy = [hocbf.EnergyBarrier(b, ALPHA_E, bounds=bounds) for b in limits]
    filters = {
        "QP (13), plain": hocbf.HOCBFFilter(arm, limits, bounds),
        "QP (20), b_F from b": hocbf.FeasibilityGuaranteedFilter(arm, limits, bounds),
        "QP (55), energy barrier": hocbf.FeasibilityGuaranteedFilter(arm, energy, bounds),
        "no filter": None,
    }
    x0 = np.array([0.6, 0.0, 0.0, 0.0])
    runs = {
        label: hocbf.simulate(arm, nominal, flt, x0=x0, dt=0.005, duration=3.0)
        for label, flt in filters.items()
    }
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharex=True, layout="constrained")
    for label, traj in runs.items():
        b = min(traj.barrier_values(limit).min() for limit in limits)
        infeasible = traj.count(hocbf.QPStatus.INFEASIBLE)
        err = np.abs(traj.x[-1, :2] - Q_REF)
        print(
            f"{label:24s} min b = {b:+.3f} rad, infeasible QPs = {infeasible:3d}, "
            f"final |q - q_ref| = {err.round(2)} rad"
        )
        style = "--" if label.startswith("QP (13)") else "-"  # QP (20) lies on it here
        for j, ax in enumerate(axes):
            ax.plot(traj.t, traj.x[:, j], style, label=label, zorder=3 if style == "--" else 2)
    for j, (ax, lows) in enumerate(zip(axes, ([Q1_MIN], [-Q2_LIMIT, Q2_LIMIT]), strict=True)):
        for limit in lows:
            ax.axhline(limit, color="tab:red", lw=1.0, ls="--")
        ax.axhline(Q_REF[j], color="k", lw=0.8, ls=":")
        ax.set(xlabel="t [s]", ylabel=f"q{j + 1} [rad]", title=f"joint {j + 1} (limits dashed)")
    axes[0].legend(fontsize="small")
    out.mkdir(parents=True, exist_ok=True)
    print(f"wrote {save(fig, out / '08_vertical_arm.png')}")
    fig = plot_trajectory(
        runs["QP (55), energy barrier"], limits, bounds,
        state_labels=["q1 [rad]", "q2 [rad]", "q1' [rad/s]", "q2' [rad/s]"],
        input_labels=["u1 [N m]", "u2 [N m]"], title="vertical arm, QP (55)",
    )  # fmt: skip
    print(f"wrote {save(fig, out / '08_vertical_arm_trajectory.png')}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples"))
    main(parser.parse_args().out)
