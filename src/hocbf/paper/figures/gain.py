"""The adaptive gain k_F(t) of Theorem 1 and the feasibility barrier b_F(t)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from hocbf.paper.scenarios.run_result import RunResult
from hocbf.plotting.style import (
    CASE_COLORS,
    mark_steps,
    method_style,
    stacked_pair,
)

REMARK2_COLOR = "#ff7f0e"
SYMLOG_RATIO = 50.0  # k_F is drawn on a symlog scale when max(k_F) > this * median(k_F)


def info_bool(info: dict, key: str, n: int) -> np.ndarray | None:
    """``info[key]`` as an (n,) bool mask (NaN and missing steps are False; a per-barrier
    (n, N) entry is True where any barrier's is), or None."""
    if key not in info:
        return None
    raw = np.asarray(info[key]).reshape(n, -1)
    if raw.dtype == bool:
        return raw.any(axis=1)
    if raw.dtype.kind in "fiu":
        values = raw.astype(float)
        return (np.isfinite(values) & (values != 0)).any(axis=1)
    return np.array([any(str(v).lower() in ("true", "1") for v in row) for row in raw], dtype=bool)


def plot_gain(run: RunResult, axes: Sequence[Axes] | None = None) -> Figure:
    """k_F(t) (top) and b_F(t) (bottom) of one run, read from ``run.trajectory.info``.

    Steps without a feasibility-guaranteed QP hold NaN and show as gaps. With a Type-2
    filter (``info["active_index"]``) each obstacle's active stretches get their own
    colour. Steps where ``info["remark2"]`` is true (Remark 2 rescaled the class-K terms)
    are marked by orange ticks on both panels. When k_F spikes (max > 50 x median) its
    panel uses a symlog scale.

    Args:
        run: a RunResult whose trajectory info has ``"k_F"`` and ``"b_F"`` (N,) arrays
            (a missing key leaves its panel with a note instead of a line).
        axes: ``[ax_k, ax_b]``; a new figure is made when None.

    Returns:
        The Figure. Lines carry ``gid`` ``"k_F"`` / ``"b_F"`` (``"k_F:<i>"`` per active
        obstacle i, 1-based, for a Type-2 run); the Remark 2 tick line ``"remark2"``.
    """
    fig, ax_k, ax_b = stacked_pair(axes, (8.0, 5.0), "plot_gain")
    traj = run.trajectory
    n = traj.n_steps
    t = np.asarray(traj.t, dtype=float)
    active = _active_index(traj.info, n)
    for ax, key, ylabel in (
        (ax_k, "k_F", r"$k_F$ [1/s]"),
        (ax_b, "b_F", r"$b_F(x)$ [N m/s]"),
    ):
        if key not in traj.info:
            ax.text(
                0.5,
                0.5,
                f'no info["{key}"] in this run',
                transform=ax.transAxes,
                ha="center",
                va="center",
                color="0.4",
            )
        else:
            _draw_signal(ax, t[:n], np.asarray(traj.info[key], dtype=float), key, active, run)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    ax_b.axhline(0.0, color="black", lw=0.9, gid="zero")
    if "k_F" in traj.info:
        _scale_gain_axis(ax_k, np.asarray(traj.info["k_F"], dtype=float))
    remark2 = info_bool(traj.info, "remark2", n)
    if remark2 is not None:
        count = int(remark2.sum())
        for ax, label in ((ax_k, f"Remark 2 fired ({count})"), (ax_b, None)):
            mark_steps(ax, t, remark2, label, color=REMARK2_COLOR, gid="remark2", spans=False)
    ax_k.set_xlim(float(t[0]), float(t[-1]))
    ax_b.set_xlabel("t [s]")
    ax_k.set_title(f"{method_style(run.method).label}: adaptive gain $k_F$ (Theorem 1)")
    ax_b.set_title("feasibility barrier $b_F$")
    for ax in (ax_k, ax_b):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(
                loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", borderaxespad=0
            )
    return fig


def _scale_gain_axis(ax: Axes, k_F: np.ndarray) -> None:
    """Symlog y (linear below 1/s) when k_F has spikes far above its usual value: the
    Theorem 1 update can raise k_F by orders of magnitude for a few steps."""
    finite = k_F[np.isfinite(k_F)]
    if finite.size and finite.max() > SYMLOG_RATIO * max(float(np.median(finite)), 1e-12):
        ax.set_yscale("symlog", linthresh=1.0)


def _active_index(info: dict, n: int) -> np.ndarray | None:
    if "active_index" not in info:
        return None
    idx = np.asarray(info["active_index"], dtype=float).reshape(n)
    idx = np.where(np.isfinite(idx), idx, -1).astype(int)
    return idx if np.any(idx >= 0) else None


def _draw_signal(
    ax: Axes,
    t: np.ndarray,
    y: np.ndarray,
    key: str,
    active: np.ndarray | None,
    run: RunResult,
) -> None:
    if y.ndim > 1:  # per barrier: a Type-2 run has one finite column, the active filter's
        y = y.reshape(len(t), -1)
        finite = np.isfinite(y)
        y = np.where(finite.any(axis=1), y[np.arange(len(t)), np.argmax(finite, axis=1)], np.nan)
    if active is None:
        ax.plot(t, y, color=method_style(run.method).color, lw=1.4, gid=key)
        return
    for i in sorted(set(active[active >= 0].tolist())):
        yi = np.where(active == i, y, np.nan)
        ax.plot(
            t,
            yi,
            color=CASE_COLORS[i % len(CASE_COLORS)],
            lw=1.4,
            gid=f"{key}:{i + 1}",
            label=f"obstacle {i + 1} active" if key == "k_F" else None,
        )
