"""Joint torques with their bounds and the infeasible QPs marked (the paper's Figs. 7-8)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from hocbf.paper.scenarios.run_result import RunResult
from hocbf.plotting.style import (
    JOINT_COLORS,
    figure_and_axes,
    mark_steps,
    method_style,
    stacked_pair,
    step_values,
)


def draw_bounds(
    ax: Axes,
    t: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    color: str | None = None,
    label: str | None = "input bounds",
    joints: Sequence[int] | None = None,
) -> None:
    """The input bounds as dashed step lines (``gid`` ``"bound"``).

    When every joint (of ``joints``, default all) shares its bounds one pair is drawn, in
    ``color`` (default black); otherwise one pair per joint, in ``color`` or the joint's.
    """
    lower = np.asarray(lower, dtype=float).reshape(len(t) - 1, -1)
    upper = np.asarray(upper, dtype=float).reshape(len(t) - 1, -1)
    cols = list(range(lower.shape[1])) if joints is None else list(joints)
    lower, upper = lower[:, cols], upper[:, cols]
    shared = np.allclose(lower, lower[:, :1]) and np.allclose(upper, upper[:, :1])
    for j in [0] if shared else range(len(cols)):
        c = color or ("black" if shared else JOINT_COLORS[cols[j] % len(JOINT_COLORS)])
        name = label if shared or label is None else f"{label} of $u_{cols[j] + 1}$"
        for k, side in enumerate((lower, upper)):
            ts, ys = step_values(t, side[:, j])
            ax.plot(
                ts,
                ys,
                drawstyle="steps-post",
                color=c,
                linestyle="--",
                lw=1.0,
                label=name if k == 0 else None,
                gid="bound",
                zorder=1.5,
            )


def pad_to_bounds(ax: Axes, lower: np.ndarray, upper: np.ndarray, u: np.ndarray) -> None:
    """y-limits holding bounds and inputs, with head-room for the rug of marked steps."""
    finite = np.concatenate(
        [np.ravel(a)[np.isfinite(np.ravel(a))] for a in (lower, upper, u)] + [np.zeros(1)]
    )
    lo, hi = float(finite.min()), float(finite.max())
    span = max(hi - lo, 1e-9)
    ax.set_ylim(lo - 0.08 * span, hi + 0.16 * span)


def plot_inputs(
    run: RunResult,
    ax: Axes | None = None,
    title: str | None = None,
    legend: bool = True,
) -> Figure:
    """The torques u_1..u_3 of one run against time, with its input bounds and every
    step whose QP was certified infeasible (``run.infeasible``) marked by a red tick at
    the top of the axes and a red span; the title counts them.

    Args:
        run: the RunResult.
        ax: the axes to draw into; a new figure is made when None.
        title: title prefix; defaults to the method's label. The infeasible count follows.
        legend: draw a legend (outside the axes, on the right).

    Returns:
        The Figure. Torque lines carry ``gid`` ``"u1"``, ``"u2"``, ...; bound lines
        ``"bound"``; the tick line ``"infeasible"`` has one point per infeasible step.
    """
    fig, ax = figure_and_axes(ax, (9.0, 3.6))
    traj = run.trajectory
    t = np.asarray(traj.t, dtype=float)
    u = np.asarray(traj.u, dtype=float).reshape(traj.n_steps, -1)
    draw_bounds(ax, t, run.lower, run.upper)
    for j in range(u.shape[1]):
        ts, us = step_values(t, u[:, j])
        ax.plot(
            ts,
            us,
            drawstyle="steps-post",
            color=JOINT_COLORS[j % 3],
            lw=1.3,
            label=f"$u_{j + 1}$",
            gid=f"u{j + 1}",
            zorder=2,
        )
    mask = np.asarray(run.infeasible, dtype=bool)
    n_bad = int(mask.sum())
    mark_steps(ax, t, mask, label=f"infeasible QP ({n_bad})")
    pad_to_bounds(ax, run.lower, run.upper, u)
    ax.set_xlim(float(t[0]), float(t[-1]))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("torque u [N m]")
    ax.grid(True, alpha=0.3)
    head = method_style(run.method).label if title is None else title
    ax.set_title(f"{head}: {n_bad} infeasible QP{'' if n_bad == 1 else 's'} in {len(mask)} steps")
    if legend:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", borderaxespad=0)
    return fig


def plot_inputs_comparison(
    proposed: RunResult,
    baseline: RunResult,
    axes: Sequence[Axes] | None = None,
) -> Figure:
    """Figs. 7/8: (a) the torques of ``proposed``, (b) of ``baseline`` (without the
    feasibility constraint), stacked with a shared time axis and the same y-limits.

    Args:
        proposed, baseline: RunResults of the same scenario.
        axes: ``[ax_a, ax_b]``; a new figure is made when None.

    Returns:
        The Figure, its two axes laid out as in :func:`plot_inputs`.
    """
    fig, ax_a, ax_b = stacked_pair(axes, (9.0, 6.4), "plot_inputs_comparison")
    for ax, run, tag in ((ax_a, proposed, "(a)"), (ax_b, baseline, "(b)")):
        plot_inputs(run, ax=ax, title=f"{tag} {method_style(run.method).label}")
    lo = min(ax_a.get_ylim()[0], ax_b.get_ylim()[0])
    hi = max(ax_a.get_ylim()[1], ax_b.get_ylim()[1])
    for ax in (ax_a, ax_b):
        ax.set_ylim(lo, hi)
    ax_a.set_xlabel("")
    return fig
