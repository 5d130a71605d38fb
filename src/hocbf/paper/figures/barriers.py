"""Barrier responses b_i(t) and psi_1^i(t) of every obstacle (the paper's Fig. 6).

Colour tells the method, line style the obstacle. A narrow zoom panel beside each main
panel shows the closest approach to zero, which the main panel's scale hides (b is of
order 1 m^2 far from an obstacle and of order 1e-3 m^2 at the closest point).
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle

from hocbf.paper.scenarios.run_result import RunResult
from hocbf.plotting.style import (
    OBSTACLE_LINESTYLES,
    checked_axes,
    checked_runs,
    method_style,
    root_figure,
)

ZOOM_HALF_WIDTH = 0.08  # half-width of the zoom window, as a fraction of the run length


def plot_barriers(
    runs: Sequence[RunResult] | RunResult,
    axes: Sequence[Axes] | None = None,
    zoom: bool = True,
) -> Figure:
    """b_i(t) (top) and psi_1^i(t) (bottom) for every obstacle i of every run, with 0 drawn.

    Args:
        runs: RunResults (one scenario; each may have several obstacles).
        axes: ``[ax_b, ax_psi]``, or ``[ax_b, ax_psi, zoom_b, zoom_psi]`` when ``zoom``;
            a new figure (main panels left, zoom panels right) is made when None.
        zoom: add the zoom panels around the closest approach to 0.

    Returns:
        The Figure. Each main axes holds one line per (run, obstacle) with ``gid``
        ``"b:<method>:<i>"`` / ``"psi1:<method>:<i>"`` (i from 1) and the zero line
        (``gid`` ``"zero"``); zoom panels hold the same lines.
    """
    runs = checked_runs(runs, "plot_barriers")
    if axes is None:
        fig, grid = plt.subplots(
            2,
            2 if zoom else 1,
            figsize=(10.0 if zoom else 8.0, 6.0),
            layout="constrained",
            sharex="col",
            squeeze=False,
            gridspec_kw={"width_ratios": [3, 1]} if zoom else None,
        )
        main, zooms = [grid[0, 0], grid[1, 0]], ([grid[0, 1], grid[1, 1]] if zoom else [])
    else:
        flat = checked_axes(axes, 4 if zoom else 2, f"plot_barriers(zoom={zoom})")
        main, zooms = flat[:2], flat[2:]
        fig = root_figure(main[0])
    series_sets = (
        ("b", r"$b_i(x)$ [m$^2$]", [r.b for r in runs]),
        ("psi1", r"$\psi_1^i(x)$ [m$^2$/s]", [r.psi1 for r in runs]),
    )
    window = None  # chosen on b, the same event shown for psi_1
    for k, (key, ylabel, values) in enumerate(series_sets):
        ax = main[k]
        lines = _draw(ax, runs, values, key)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        window = window or _zoom_window(lines)
        if zooms and window is not None:
            _draw(zooms[k], runs, values, key)
            _zoom_to(zooms[k], ax, lines, window)
            zooms[k].grid(True, alpha=0.3)
            zooms[k].set_title("zoom: closest approach", fontsize="small")
    main[0].set_title(r"(a) $b_i(x)$")
    main[1].set_title(r"(b) $\psi_1^i(x) = \dot b_i + k_1^i b_i$")
    main[1].set_xlabel("t [s]")
    if zooms:
        zooms[1].set_xlabel("t [s]")
    _legend(main[0], runs, fig if axes is None else None)
    return fig


def _draw(ax: Axes, runs: list[RunResult], values: list[np.ndarray], key: str) -> list[Line2D]:
    lines = []
    for run, y in zip(runs, values, strict=True):
        style = method_style(run.method)
        y = np.asarray(y, dtype=float).reshape(len(run.trajectory.t), -1)
        for i in range(y.shape[1]):
            (line,) = ax.plot(
                run.trajectory.t,
                y[:, i],
                color=style.color,
                linestyle=OBSTACLE_LINESTYLES[i % len(OBSTACLE_LINESTYLES)],
                lw=0.85 * style.linewidth,
                gid=f"{key}:{run.method}:{i + 1}",
                zorder=style.zorder,
            )
            lines.append(line)
    ax.axhline(0.0, color="black", lw=0.9, gid="zero", zorder=1)
    return lines


def _zoom_window(lines: list[Line2D]) -> tuple[float, float] | None:
    """A time window centred on the minimum closest to 0 over all ``lines``."""
    best: tuple[float, float] | None = None  # (|min|, time of min)
    spans = []
    for line in lines:
        t, y = (np.asarray(v, dtype=float) for v in line.get_data())
        if np.any(np.isfinite(y)):
            k = int(np.nanargmin(y))
            best = min(best, (abs(y[k]), t[k])) if best else (abs(y[k]), t[k])
            spans.append(float(np.ptp(t)))
    if best is None:
        return None
    half = ZOOM_HALF_WIDTH * max(spans)
    return best[1] - half, best[1] + half


def _zoom_to(zoom: Axes, main: Axes, lines: list[Line2D], window: tuple[float, float]) -> None:
    """Limit ``zoom`` to ``window`` and a y-range showing each line's dip toward 0 there
    (a minimum inside the window, not at its edge); outline the window on ``main``."""
    t0, t1 = window
    dips: list[float] = []
    edges: list[float] = []
    for line in lines:
        t, y = (np.asarray(v, dtype=float) for v in line.get_data())
        inside = np.flatnonzero((t >= t0) & (t <= t1) & np.isfinite(y))
        if inside.size == 0:
            continue
        k = inside[int(np.argmin(y[inside]))]
        (dips if inside[0] < k < inside[-1] else edges).append(float(y[k]))
    lows = np.array(dips or edges or [0.0])
    scale = float(np.max(np.abs(lows)))
    if scale == 0.0:
        scale = 1e-3 * max(float(np.ptp(main.get_ylim())), 1e-12)
    y0 = min(0.0, float(lows.min())) - 0.3 * scale
    y1 = max(0.0, float(lows.max())) + 2.0 * scale
    zoom.set_xlim(t0, t1)
    zoom.set_ylim(y0, y1)
    main.add_patch(
        Rectangle(
            (t0, y0),
            t1 - t0,
            y1 - y0,
            fill=False,
            edgecolor="0.3",
            lw=0.8,
            zorder=6,
            gid="zoom_window",
        )
    )


def _legend(ax: Axes, runs: list[RunResult], fig: Figure | None) -> None:
    """Colour = method, line style = obstacle: below the panels when the figure is ours
    (it then has constrained layout), else in ``ax`` where it covers least."""
    methods = list(dict.fromkeys(r.method for r in runs))
    handles = [
        Line2D(
            [],
            [],
            color=method_style(m).color,
            lw=method_style(m).linewidth,
            label=method_style(m).label,
        )
        for m in methods
    ]
    n_obs = max(np.asarray(r.b).reshape(len(r.trajectory.t), -1).shape[1] for r in runs)
    handles += [
        Line2D(
            [],
            [],
            color="0.2",
            linestyle=OBSTACLE_LINESTYLES[i % len(OBSTACLE_LINESTYLES)],
            label=f"obstacle {i + 1}",
        )
        for i in range(n_obs if n_obs > 1 else 0)
    ]
    if fig is not None:
        fig.legend(
            handles=handles,
            loc="outside lower center",
            ncol=min(len(handles), 6),
            fontsize="small",
            frameon=False,
        )
    else:
        ax.legend(handles=handles, loc="best", fontsize="small", framealpha=0.9)
