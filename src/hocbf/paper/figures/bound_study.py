"""The proposed method under different input bounds (the paper's Fig. 9).

(a) end-effector paths of every case; (b) the torques of the cases with fixed bounds,
one row per joint; (c) the torques of the time-varying case(s) with their bounds. Colour
tells the case in all three columns; bounds are dashed in the case's colour.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from hocbf.paper.figures.inputs import draw_bounds, pad_to_bounds
from hocbf.paper.figures.paths import (
    draw_obstacles,
    draw_reference_and_start,
    finish_path_axes,
    unique_obstacles,
)
from hocbf.paper.scenarios.run_result import RunResult
from hocbf.plotting.style import (
    CASE_COLORS,
    PlotError,
    checked_axes,
    checked_runs,
    mark_steps,
    root_figure,
    step_values,
)

N_JOINTS = 3
N_AXES = 1 + 2 * N_JOINTS
TIME_VARYING_TOL = 1e-9  # N m; a bound whose range over the run exceeds this varies in time


def is_time_varying(run: RunResult) -> bool:
    """True when some input bound of ``run`` changes during the run."""
    return bool(
        np.ptp(np.asarray(run.lower, dtype=float), axis=0).max() > TIME_VARYING_TOL
        or np.ptp(np.asarray(run.upper, dtype=float), axis=0).max() > TIME_VARYING_TOL
    )


def describe_bounds(run: RunResult) -> str:
    """A legend label for the bounds of ``run``, e.g. ``u_min = -4 N m`` (paper style)."""
    if is_time_varying(run):
        return "time-varying bounds"
    lo = np.asarray(run.lower, dtype=float)[0]
    hi = np.asarray(run.upper, dtype=float)[0]
    if np.allclose(lo, lo[0]) and np.allclose(hi, hi[0]):
        if np.isclose(hi[0], -lo[0]):
            return rf"$u_{{min}} = {lo[0]:g}$ N m"
        return rf"$u \in [{lo[0]:g}, {hi[0]:g}]$ N m"
    return f"u in [{np.array2string(lo, precision=3)}, {np.array2string(hi, precision=3)}] N m"


def plot_bound_study(
    runs: Sequence[RunResult],
    axes: Sequence[Axes] | None = None,
    labels: Sequence[str] | None = None,
) -> Figure:
    """Fig. 9: runs of one method under different input bounds.

    Args:
        runs: one RunResult per bound case, e.g. u_min = -5, -4, -3 and a time-varying
            case; a run counts as time-varying when its ``lower``/``upper`` change in time.
        axes: 7 axes ``[a, b_u1, b_u2, b_u3, c_u1, c_u2, c_u3]``; a new figure is made
            when None (paths on the left, fixed cases in the middle, time-varying right).
        labels: one legend label per run; default from the bounds (:func:`describe_bounds`).

    Returns:
        The Figure. In (a) each case's path has ``gid`` ``"path:<k>"`` (k = index in
        ``runs``); in (b)/(c) torque lines ``"u<j>:<k>"``, bounds ``"bound"``, and the
        tick line ``"infeasible"`` marks steps infeasible in any case of the column.
    """
    runs = checked_runs(runs, "plot_bound_study")
    if labels is None:
        labels = [describe_bounds(r) for r in runs]
    elif len(labels) != len(runs):
        raise PlotError(f"labels needs one entry per run: {len(runs)} runs, {len(labels)} labels")
    if axes is None:
        fig = plt.figure(figsize=(15.0, 7.5), layout="constrained")
        gs = fig.add_gridspec(N_JOINTS, 3, width_ratios=[1.25, 1.0, 1.0])
        ax_a = fig.add_subplot(gs[:, 0])
        col_b = [fig.add_subplot(gs[0, 1])]
        col_b += [fig.add_subplot(gs[j, 1], sharex=col_b[0]) for j in range(1, N_JOINTS)]
        col_c = [fig.add_subplot(gs[0, 2])]
        col_c += [fig.add_subplot(gs[j, 2], sharex=col_c[0]) for j in range(1, N_JOINTS)]
    else:
        flat = checked_axes(axes, N_AXES, "plot_bound_study")
        ax_a, col_b, col_c = flat[0], flat[1 : 1 + N_JOINTS], flat[1 + N_JOINTS :]
        fig = root_figure(ax_a)
    colors = [CASE_COLORS[k % len(CASE_COLORS)] for k in range(len(runs))]
    counts = [int(np.asarray(r.infeasible).sum()) for r in runs]

    draw_obstacles(ax_a, unique_obstacles(runs))
    draw_reference_and_start(ax_a, runs[0])
    for k, run in enumerate(runs):
        ee = np.asarray(run.ee, dtype=float)
        n_bad = counts[k]
        ax_a.plot(
            ee[:, 0],
            ee[:, 1],
            color=colors[k],
            lw=1.6,
            label=f"{labels[k]} ({n_bad} infeasible QP{'' if n_bad == 1 else 's'})",
            gid=f"path:{k}",
            zorder=3,
        )
    finish_path_axes(ax_a, "(a) end-effector paths")
    ax_a.legend(loc="best", fontsize="small", framealpha=0.9)

    varying = [is_time_varying(r) for r in runs]
    for col, want, title in (
        (col_b, False, "(b) fixed input bounds"),
        (col_c, True, "(c) time-varying input bounds"),
    ):
        chosen = [k for k in range(len(runs)) if varying[k] == want]
        _draw_column(col, [runs[k] for k in chosen], [colors[k] for k in chosen], chosen)
        col[0].set_title(title)
    col_b[0].plot([], [], color="0.3", lw=1.2, label="u (solid)")
    col_b[0].plot([], [], color="0.3", lw=1.0, linestyle="--", label="bounds (dashed)")
    col_b[0].legend(
        loc="lower left",
        bbox_to_anchor=(0.0, 1.12),
        ncol=2,
        fontsize="small",
        frameon=False,
        borderaxespad=0,
    )
    return fig


def _draw_column(
    col: list[Axes], runs: list[RunResult], colors: list[str], indices: list[int]
) -> None:
    for j, ax in enumerate(col):
        ax.set_ylabel(f"$u_{j + 1}$ [N m]")
        ax.grid(True, alpha=0.3)
        if not runs:
            ax.text(
                0.5,
                0.5,
                "no such case",
                transform=ax.transAxes,
                ha="center",
                va="center",
                color="0.4",
            )
            continue
        for run, color, k in zip(runs, colors, indices, strict=True):
            t = np.asarray(run.trajectory.t, dtype=float)
            u = np.asarray(run.trajectory.u, dtype=float).reshape(run.trajectory.n_steps, -1)
            draw_bounds(ax, t, run.lower, run.upper, color=color, label=None, joints=[j])
            ts, us = step_values(t, u[:, j])
            ax.plot(ts, us, drawstyle="steps-post", color=color, lw=1.2, gid=f"u{j + 1}:{k}")
        t0 = runs[0].trajectory.t
        mask = np.zeros(len(t0) - 1, dtype=bool)
        for run in runs:
            if len(run.trajectory.t) == len(t0):
                mask |= np.asarray(run.infeasible, dtype=bool)
        mark_steps(ax, np.asarray(t0, dtype=float), mask, label=None)
        lo = np.concatenate([np.asarray(r.lower, dtype=float)[:, j] for r in runs])
        hi = np.concatenate([np.asarray(r.upper, dtype=float)[:, j] for r in runs])
        us_all = np.concatenate([np.asarray(r.trajectory.u, dtype=float)[:, j] for r in runs])
        pad_to_bounds(ax, lo, hi, us_all)
        ax.set_xlim(float(t0[0]), max(float(r.trajectory.t[-1]) for r in runs))
    col[-1].set_xlabel("t [s]")
    for ax in col[:-1]:
        ax.tick_params(labelbottom=False)
