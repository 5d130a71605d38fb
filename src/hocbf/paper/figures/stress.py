"""Stress maps: one heat-map panel per method over a 2-D sweep (``hocbf.paper.stress``).

Every panel of a figure shares one colour scale. Cells are marked where the method went
unsafe (x: min b < 0) or had certified-infeasible QPs (o); a dashed line is drawn where
the energy barrier at the start, b_D(x0), changes sign (beyond it the proposed method
starts outside its safe set and its guarantee does not apply).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Colormap, Normalize, TwoSlopeNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from hocbf.paper.stress_report import StressResult
from hocbf.plotting.style import PlotError, checked_axes, method_style, root_figure

ANNOTATE_MAX_GRID = 8  # write each cell's value when neither axis has more points


@dataclass(frozen=True)
class MapMetric:
    """How one metric is drawn: colour bar label, colour map, and whether it needs a QP."""

    label: str
    cmap: str
    diverging: bool = False  # centred at 0 (negative = bad)
    qp_only: bool = False


MAP_METRICS: dict[str, MapMetric] = {
    "infeasible_fraction": MapMetric(
        "fraction of steps with a certified-infeasible QP", "YlOrRd", qp_only=True
    ),
    "min_b": MapMetric(r"min $b$ over the run [m$^2$] (< 0: unsafe)", "RdBu", diverging=True),
    "min_clearance": MapMetric("min clearance to the obstacle [m] (< 0: inside)", "RdBu", True),
    "remark2_steps": MapMetric("steps with Remark 2 [-]", "Purples"),
    "max_abs_u": MapMetric(r"max $|u_j|$ [N m]", "viridis"),
}
STRESS_METRICS = ("infeasible_fraction", "min_b")  # the maps `hocbf stress` writes


def map_methods(result: StressResult, metric: str) -> list[str]:
    """The methods that get a panel for ``metric`` (no QP, no infeasibility panel)."""
    spec = _spec(metric)
    methods = [m for m in result.methods if not spec.qp_only or _has_qp(result, m)]
    if not methods:
        raise PlotError(f"no method of {list(result.methods)} has a QP to map {metric!r}")
    return methods


def plot_stress_map(
    result: StressResult, metric: str, axes: Sequence[Axes] | None = None
) -> Figure:
    """Heat maps of ``metric`` over the sweep, one panel per method (shared colour scale).

    Args:
        result: a sweep run by :func:`hocbf.paper.stress.run_sweep`.
        metric: a key of :data:`MAP_METRICS`.
        axes: one Axes per method of :func:`map_methods`; a new figure when None.

    Returns:
        The Figure. Panel artists have ``gid`` ``"map:<method>"`` (the cells),
        ``"unsafe:<method>"`` and ``"infeasible:<method>"`` (markers, one per marked
        cell) and ``"start_outside"`` (the b_D(x0) = 0 line, when it is on the grid).
    """
    spec = _spec(metric)
    methods = map_methods(result, metric)
    if axes is None:
        ncols = min(len(methods), 4)
        nrows = math.ceil(len(methods) / ncols)
        fig, grid = plt.subplots(
            nrows,
            ncols,
            figsize=(3.6 * ncols + 1.2, 3.3 * nrows + 0.9),
            layout="constrained",
            squeeze=False,
        )
        flat = list(grid.ravel())
        for ax in flat[len(methods) :]:
            ax.set_visible(False)
        panels = flat[: len(methods)]
    else:
        panels = checked_axes(axes, len(methods), "plot_stress_map")
        fig = root_figure(panels[0])
    values = {m: result.grid(m, metric) for m in methods}
    norm = _norm(np.concatenate([v.ravel() for v in values.values()]), spec)
    cmap = _cmap(spec)
    xs, ys = result.x_values, result.y_values
    b_D0 = result.grid(methods[0], "b_D0")
    start_line = bool(np.nanmin(b_D0) < 0 < np.nanmax(b_D0))
    for ax, method in zip(panels, methods, strict=True):
        ax.pcolormesh(
            _edges(xs), _edges(ys), values[method], cmap=cmap, norm=norm, gid=f"map:{method}"
        )
        if len(xs) <= ANNOTATE_MAX_GRID and len(ys) <= ANNOTATE_MAX_GRID:
            _annotate(ax, xs, ys, values[method], cmap, norm, metric)
        _mark(ax, xs, ys, result.grid(method, "min_b") < 0, "x", f"unsafe:{method}", -0.22)
        if _has_qp(result, method):
            bad = result.grid(method, "infeasible_steps") > 0
            _mark(ax, xs, ys, bad, "o", f"infeasible:{method}", 0.22)
        if start_line:
            line = ax.contour(xs, ys, b_D0, levels=[0.0], colors="k", linestyles="--")
            line.set_gid("start_outside")
        ax.set_title(method_style(method).label, fontsize="medium")
        ax.set_xlabel(result.sweep.x.label)
        ax.set_ylabel(result.sweep.y.label)
    scale = ScalarMappable(norm=norm, cmap=cmap)
    bar = fig.colorbar(scale, ax=panels, label=spec.label, shrink=0.9, format="{x:.2g}")
    if isinstance(norm, TwoSlopeNorm):  # ticks on both halves, however unequal they are
        lo, hi = float(norm.vmin or 0.0), float(norm.vmax or 0.0)
        bar.set_ticks([*np.linspace(lo, 0.0, 3), *np.linspace(0.0, hi, 5)[1:]])
    fig.suptitle(
        f"stress sweep '{result.sweep.name}': {metric.replace('_', ' ')} "
        f"({len(xs)} x {len(ys)} cells, {result.duration:g} s horizon)",
        fontsize="medium",
    )
    _legend(fig, start_line)
    return fig


def _spec(metric: str) -> MapMetric:
    try:
        return MAP_METRICS[metric]
    except KeyError:
        raise PlotError(f"unknown map metric {metric!r}; valid: {sorted(MAP_METRICS)}") from None


def _has_qp(result: StressResult, method: str) -> bool:
    return any(c.has_qp for c in result.cells if c.method == method)


def _edges(centres: np.ndarray) -> np.ndarray:
    """Cell edges around evenly or unevenly spaced centres (n,) -> (n + 1,)."""
    c = np.asarray(centres, dtype=float)
    mid = (c[:-1] + c[1:]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _norm(values: np.ndarray, spec: MapMetric) -> Normalize:
    finite = values[np.isfinite(values)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if spec.diverging:  # white at 0; each sign uses its own full half of the map
        scale = max(abs(lo), abs(hi), 1e-12)
        vmin = lo if lo < 0 else -0.1 * scale
        vmax = hi if hi > 0 else 0.1 * scale
        return TwoSlopeNorm(vcenter=0.0, vmin=vmin, vmax=vmax)
    if spec.qp_only:  # zero is drawn as "under" (white): any infeasibility shows
        return Normalize(vmin=1e-12, vmax=max(hi, 1e-3))
    return Normalize(vmin=min(lo, hi - 1e-12), vmax=hi)


def _cmap(spec: MapMetric) -> Colormap:
    cmap = colormaps[spec.cmap]
    return cmap.with_extremes(under="white", bad="0.85") if spec.qp_only else cmap


def _annotate(ax, xs, ys, values, cmap, norm, metric: str) -> None:
    """Each cell's value in its lower half (the markers take the upper half)."""
    y_lift = np.diff(_edges(ys))
    for iy, y in enumerate(ys):
        for ix, x in enumerate(xs):
            v = values[iy, ix]
            if not np.isfinite(v):
                continue
            r, g, b, _ = cmap(norm(v))
            color = "white" if 0.299 * r + 0.587 * g + 0.114 * b < 0.5 else "black"
            text = _cell_text(v, metric)
            ax.text(
                x, y - 0.12 * y_lift[iy], text, ha="center", va="center", fontsize=6, color=color
            )


def _cell_text(v: float, metric: str) -> str:
    if metric != "infeasible_fraction" or v == 0:
        return f"{v:.2g}"
    return f"{100 * v:.0f}%" if v >= 0.01 else f"{100 * v:.1g}%"  # never "0%" for v > 0


def _mark(ax, xs, ys, mask: np.ndarray, marker: str, gid: str, shift: float) -> None:
    """One marker per True cell, in the cell's upper half, ``shift`` cell widths from the
    centre (the unsafe and infeasible markers sit side by side)."""
    iy, ix = np.nonzero(mask)
    width, height = np.diff(_edges(xs)), np.diff(_edges(ys))
    ax.scatter(
        np.asarray(xs)[ix] + shift * width[ix],
        np.asarray(ys)[iy] + 0.22 * height[iy],
        s=45,
        marker=marker,
        **({"facecolors": "none", "edgecolors": "black"} if marker == "o" else {"c": "black"}),
        linewidths=1.3,
        gid=gid,
        zorder=4,
    )


def _legend(fig: Figure, start_line: bool) -> None:
    handles = [
        Line2D([], [], ls="none", marker="x", color="black", mew=1.3, label="min b < 0 (unsafe)"),
        Line2D(
            [], [], ls="none", marker="o", mfc="none", color="black", label="infeasible QPs (> 0)"
        ),
    ]
    if start_line:
        handles.append(
            Line2D(
                [],
                [],
                color="black",
                ls="--",
                label=r"$b_D(x_0) = 0$: past it the proposed method starts outside $b_D \geq 0$",
            )
        )
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), frameon=False)
