"""Shared look of every hocbf figure: method colours and labels, axes helpers, ``save``.

One method keeps one colour and one label in every figure. The three methods of the
paper have fixed styles; any other method name gets a stable colour from a small palette
(chosen from a checksum of the name, so it does not depend on plotting order).
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.transforms import blended_transform_factory

from hocbf.errors import PlotError

DPI = 120
INFEASIBLE_COLOR = "#d62728"
REFERENCE_COLOR = "black"
OBSTACLE_FACE = "#b2182b"
JOINT_COLORS = ("#1f77b4", "#2ca02c", "#9467bd")
OBSTACLE_LINESTYLES: tuple[Any, ...] = ("-", "--", ":", "-.")
CASE_COLORS = ("#0072B2", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#8c564b")
_FALLBACK_COLORS = ("#17becf", "#bcbd22", "#8c564b", "#e377c2", "#7f7f7f", "#1f3b73")


@dataclass(frozen=True)
class MethodStyle:
    """How one method is drawn: line colour, legend label, line style and width, z-order."""

    color: str
    label: str
    linestyle: str = "-"
    zorder: float = 2.0
    linewidth: float = 1.8


METHOD_STYLES: dict[str, MethodStyle] = {
    "proposed": MethodStyle("#0072B2", "proposed (QP 55/60)", "-", 3.0),
    "no_feasibility_constraint": MethodStyle(
        "#E69F00", "without feasibility constraint (QP 13)", "-", 2.5
    ),
    # wide, light and underneath: it mostly runs on the (dashed, black) reference
    "unfiltered": MethodStyle("#9a9a9a", "no safety filter", "-", 1.5, 3.2),
}


def method_style(method: str) -> MethodStyle:
    """The style of ``method``: fixed for the paper's three, stable for any other name."""
    if method in METHOD_STYLES:
        return METHOD_STYLES[method]
    color = _FALLBACK_COLORS[zlib.crc32(method.encode()) % len(_FALLBACK_COLORS)]
    return MethodStyle(color, method.replace("_", " "))


def save(fig: Figure, path: str | Path, dpi: int = DPI) -> Path:
    """Write ``fig`` as a PNG at ``dpi`` (creating parent folders), close it, return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, format="png")
    plt.close(fig)
    return path


def figure_and_axes(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    """``ax`` and its figure, or a new figure with one axes."""
    if ax is not None:
        return root_figure(ax), ax
    fig, new = plt.subplots(figsize=figsize, layout="constrained")
    return fig, new


def stacked_pair(
    axes: Sequence[Axes] | np.ndarray | None, figsize: tuple[float, float], what: str
) -> tuple[Figure, Axes, Axes]:
    """Two vertically stacked axes sharing x: the caller's (checked) or a new figure's."""
    if axes is None:
        fig, (top, bottom) = plt.subplots(2, 1, figsize=figsize, layout="constrained", sharex=True)
        return fig, top, bottom
    top, bottom = checked_axes(axes, 2, what)
    return root_figure(top), top, bottom


def root_figure(ax: Axes) -> Figure:
    """The top-level Figure holding ``ax`` (also when ``ax`` sits in a SubFigure)."""
    return ax.figure.figure  # type: ignore[union-attr,return-value]


def checked_axes(axes: Sequence[Axes] | np.ndarray, n: int | Sequence[int], what: str) -> list:
    """``axes`` flattened to a list, with a clear error unless it holds ``n`` axes."""
    flat = list(np.ravel(np.asarray(axes, dtype=object)))
    allowed = (n,) if isinstance(n, int) else tuple(n)
    if len(flat) not in allowed or not all(isinstance(a, Axes) for a in flat):
        raise PlotError(
            f"{what} needs {' or '.join(map(str, allowed))} matplotlib Axes, "
            f"got {len(flat)} object(s): {[type(a).__name__ for a in flat]}"
        )
    return flat


def checked_runs(runs: Any, what: str) -> list:
    """``runs`` as a non-empty list (a single RunResult is accepted too)."""
    if hasattr(runs, "trajectory"):
        return [runs]
    runs = list(runs)
    if not runs:
        raise PlotError(f"{what} needs at least one RunResult, got an empty sequence")
    return runs


def step_values(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N + 1,) times and (N, ...) per-step values -> arrays for ``drawstyle='steps-post'``.

    The last value is repeated at t[N] so that the final step is drawn to its end.
    """
    values = np.asarray(values, dtype=float)
    n = values.shape[0]
    return np.asarray(t[: n + 1], dtype=float), np.concatenate([values, values[-1:]], axis=0)


def contiguous_spans(mask: np.ndarray) -> list[tuple[int, int]]:
    """Runs of True in a (N,) mask as half-open index pairs ``[start, stop)``."""
    padded = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def mark_steps(
    ax: Axes,
    t: np.ndarray,
    mask: np.ndarray,
    label: str | None,
    color: str = INFEASIBLE_COLOR,
    gid: str = "infeasible",
    y: float = 0.97,
    spans: bool = True,
) -> None:
    """Mark every True step of ``mask``: one rug tick per step at height ``y`` (axes
    fraction; a single Line2D with ``gid``) and, if ``spans``, shaded spans over
    contiguous runs of steps (t[k] to t[k + 1])."""
    mask = np.asarray(mask, dtype=bool)
    steps = np.flatnonzero(mask)
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    (rug,) = ax.plot(
        t[steps],
        np.full(steps.size, y),
        linestyle="none",
        marker="|",
        markersize=9,
        markeredgewidth=1.2,
        color=color,
        transform=trans,
        label=label,
        gid=gid,
        clip_on=False,
        zorder=5,
    )
    rug.set_in_layout(False)  # an empty unclipped line would break constrained layout
    if spans:
        for start, stop in contiguous_spans(mask):
            ax.axvspan(t[start], t[min(stop, len(t) - 1)], color=color, alpha=0.15, lw=0)
