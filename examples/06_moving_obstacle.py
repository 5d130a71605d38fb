"""A moving obstacle: a time-varying barrier whose parameters a perception stack re-estimates.

A planar double integrator (x = [p, v], |u_i| <= 1.5 m/s^2) drives to a goal while a disc
of radius 0.4 m crosses its way: centre c(t) = c0 + v t. The filter does not know c0 and
v; each step it gets noisy estimates (as from a tracker) through ``params=``, a callable
t -> [c0_hat, v_hat]. The barrier b(t, x, p) = |p_pos - (c0 + v t)|^2 - r^2 is declared
``time_varying=True``, so its psi chain holds the partial derivatives in t (eq. 7 with
d/dt = partial_t + L_f + L_g u). The same obstacle is written a second way, with time as
an extra state tau (tau' = 1) of an augmented system: both runs agree to round-off. A
third run treats the obstacle as static at its current estimated position (no time
derivative), and a fourth has no filter.

    python examples/06_moving_obstacle.py [--out DIR]
"""

import argparse
from pathlib import Path

import casadi as ca
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import hocbf
from hocbf.controllers import Compilable
from hocbf.models import double_integrator
from hocbf.plotting import plot_path, plot_trajectory, save

RADIUS, DT, DURATION = 0.4, 0.01, 5.0
C0, V = np.array([1.6, -0.9]), np.array([0.0, 0.6])  # true centre at t = 0 [m], velocity [m/s]
GOAL = (3.0, 0.0)
ALPHAS = [hocbf.Linear(2.0), hocbf.Linear(2.0)]


def moving_disc(t, x, p):
    """b = |x_pos - (c0 + v t)|^2 - r^2 [m^2] with p = [c0 (2,), v (2,)]."""
    d = x[:2] - (p[:2] + p[2:4] * t)
    return ca.dot(d, d) - RADIUS**2


def estimates(t):
    """The tracker's (c0, v) at time t: the truth plus noise (1 cm, 1 cm/s), seeded per step."""
    rng = np.random.default_rng(int(round(t / DT)))
    return np.concatenate([C0, V]) + 0.01 * rng.standard_normal(4)


def frozen_estimates(t):
    """The obstacle taken as static where it is estimated now: c0 = c(t), v = 0."""
    p = estimates(t)
    return np.concatenate([p[:2] + p[2:] * t, [0.0, 0.0]])


def nominal(t, x):
    """PD to the goal [m/s^2], saturated; the last state (the clock, if any) is unused."""
    return ca.fmin(ca.fmax(2.0 * (ca.DM(GOAL) - x[:2]) - 2.5 * x[2:4], -1.5), 1.5)


def clock_system():
    """The double integrator with time as a state: x = [p, v, tau], tau' = 1."""
    g = ca.vertcat(ca.SX.zeros(2, 2), ca.SX.eye(2), ca.SX.zeros(1, 2))
    f = lambda x: ca.vertcat(x[2:4], 0, 0, 1)  # noqa: E731
    return hocbf.ControlAffineSystem(f, lambda x: g, 5, 2, name="double_integrator_clock")


def main(out: Path) -> None:
    bounds = hocbf.InputBounds([-1.5, -1.5], [1.5, 1.5])
    run = dict(dt=DT, duration=DURATION, params=estimates)
    # 1. time-varying barrier, parameters from perception each step (compiled rollout)
    plain = double_integrator(2)
    barrier = hocbf.HOCBF(plain, moving_disc, ALPHAS, name="disc", n_params=4, time_varying=True)
    flt = hocbf.HOCBFFilter(plain, barrier, bounds)
    ctrl = Compilable(nominal, 4, 2)
    moving = hocbf.rollout(plain, ctrl, flt, x0=np.zeros(4), **run)
    # 2. the same obstacle with time as a state of an augmented system
    clock = clock_system()
    b_clock = hocbf.HOCBF(clock, lambda x, p: moving_disc(x[4], x, p), ALPHAS, "disc", 4)
    as_state = hocbf.simulate(
        clock, Compilable(nominal, 5, 2), hocbf.HOCBFFilter(clock, b_clock, bounds),
        x0=np.zeros(5), **run,
    )  # fmt: skip
    # 3. static at the current estimate (no d/dt of the centre); 4. no filter
    frozen = hocbf.rollout(
        plain, ctrl, flt, x0=np.zeros(4), dt=DT, duration=DURATION, params=frozen_estimates
    )
    nominal_only = hocbf.rollout(plain, ctrl, None, x0=np.zeros(4), dt=DT, duration=DURATION)

    gap = max(np.abs(moving.x - as_state.x[:, :4]).max(), np.abs(moving.u - as_state.u).max())
    print(f"time-varying barrier vs time as a state: max |dx|, |du| = {gap:.1e}")
    truth = np.concatenate([C0, V])
    runs = {
        "time-varying barrier": moving,
        "time as a state": as_state,
        "static at the estimate": frozen,
        "no filter": nominal_only,
    }
    true_bs = {}  # label -> b(t) at the true c0, v
    for label, traj in runs.items():
        own = b_clock if traj.x.shape[1] == 5 else barrier
        true_b = true_bs[label] = traj.barrier_values(own, truth)
        print(f"{label:24s} min true b = {true_b.min():+.4f} m^2")

    fig, (ax_path, ax_b) = plt.subplots(1, 2, figsize=(12, 4.8), layout="constrained")
    for k, color in ((0, "0.75"), (150, "0.55"), (300, "0.35")):
        centre = C0 + V * moving.t[k]
        ax_path.add_patch(plt.Circle(centre, RADIUS, color=color, alpha=0.35))
        ax_path.annotate(f"t = {moving.t[k]:.1f} s", centre, ha="center", fontsize=7)
        ax_path.plot(*moving.x[k, :2], "o", color=color, mec="k", zorder=6)  # robot then
    plot_path(moving, discs=(), ax=ax_path, label="time-varying barrier")
    for label, color in (("static at the estimate", "#D55E00"), ("no filter", "0.4")):
        ax_path.plot(runs[label].x[:, 0], runs[label].x[:, 1], "--", color=color, label=label)
    ax_path.legend(fontsize="small", loc="upper left")
    ax_path.set_title("paths; the disc and the robot (dots) at three times")
    for label, values in true_bs.items():
        style = ":" if label == "time as a state" else "-"
        ax_b.plot(moving.t, values, style, label=label)
    ax_b.axhline(0.0, color="k", lw=0.8)
    ax_b.set(
        xlabel="t [s]",
        ylabel="true b [m^2]",
        title=f"true clearance (formulations agree to {gap:.0e})",
    )
    ax_b.set_ylim(-0.5, 3.0)
    ax_b.legend(fontsize="small")
    out.mkdir(parents=True, exist_ok=True)
    print(f"wrote {save(fig, out / '06_moving_obstacle.png')}")
    P = np.array([estimates(t) for t in moving.t])  # the estimates the filter saw
    fig = plot_trajectory(
        moving, barrier, bounds, params=[P],
        state_labels=["$p_x$ [m]", "$p_y$ [m]", "$v_x$ [m/s]", "$v_y$ [m/s]"],
        input_labels=["$a_x$", "$a_y$"], title="time-varying barrier (b at the estimates)",
    )  # fmt: skip
    print(f"wrote {save(fig, out / '06_moving_obstacle_trajectory.png')}")
    if gap > 1e-9:
        raise SystemExit("the two formulations of the moving obstacle disagree")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples"))
    main(parser.parse_args().out)
