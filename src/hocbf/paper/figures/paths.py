"""End-effector paths among the obstacles (the paper's Fig. 5)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from hocbf.models.obstacles import Obstacle
from hocbf.paper.scenarios.run_result import RunResult
from hocbf.plotting.planar import draw_obstacles
from hocbf.plotting.style import (
    REFERENCE_COLOR,
    checked_runs,
    figure_and_axes,
    method_style,
)


def unique_obstacles(runs: Sequence[RunResult]) -> list[Obstacle]:
    """The obstacles of all ``runs``, each distinct disc once, in order of appearance."""
    seen: dict[tuple[float, float, float], Obstacle] = {}
    for run in runs:
        for obs in run.obstacles:
            cx, cy = (float(v) for v in obs.center)
            seen.setdefault((cx, cy, float(obs.radius)), obs)
    return list(seen.values())


def draw_reference_and_start(ax: Axes, run: RunResult) -> None:
    """The reference path of ``run`` (dashed) and its starting point (a ring marker)."""
    ref = np.asarray(run.ee_ref, dtype=float)
    ax.plot(
        ref[:, 0],
        ref[:, 1],
        linestyle="--",
        color=REFERENCE_COLOR,
        lw=1.1,
        label="reference",
        gid="reference",
        zorder=2.2,
    )
    start = np.asarray(run.ee, dtype=float)[0]
    ax.plot(
        start[0],
        start[1],
        marker="o",
        markersize=7,
        markerfacecolor="white",
        markeredgecolor="black",
        linestyle="none",
        label="start",
        gid="start",
        zorder=4,
    )


def finish_path_axes(ax: Axes, title: str | None) -> None:
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title)


def plot_paths(
    runs: Sequence[RunResult] | RunResult,
    ax: Axes | None = None,
    title: str | None = None,
    legend: bool = True,
) -> Figure:
    """End-effector paths of several runs of one scenario (Fig. 5a or 5b).

    Draws one line per run (its method's colour and label), the reference path of the
    first run dashed, every obstacle of the runs as a shaded disc, and the start point.

    Args:
        runs: RunResults of one scenario (a single RunResult is accepted).
        ax: the axes to draw into; a new figure is made when None.
        title: axes title; defaults to the scenario name of the first run.
        legend: draw a legend.

    Returns:
        The Figure holding the axes. Lines on the axes carry ``gid`` ``"path:<method>"``,
        ``"reference"`` and ``"start"``.
    """
    runs = checked_runs(runs, "plot_paths")
    fig, ax = figure_and_axes(ax, (6.0, 5.0))
    draw_obstacles(ax, unique_obstacles(runs))
    draw_reference_and_start(ax, runs[0])
    for run in runs:
        style = method_style(run.method)
        ee = np.asarray(run.ee, dtype=float)
        ax.plot(
            ee[:, 0],
            ee[:, 1],
            color=style.color,
            linestyle=style.linestyle,
            lw=style.linewidth,
            label=style.label,
            gid=f"path:{run.method}",
            zorder=style.zorder,
        )
    finish_path_axes(ax, runs[0].scenario if title is None else title)
    if legend:
        ax.legend(loc="best", fontsize="small", framealpha=0.9)
    return fig
