"""One figure of any closed-loop run, drawn from a :class:`hocbf.Trajectory` alone.

Panels, sharing the time axis: the states; the inputs u (solid, zero-order hold) with
u_nom (dashed) and the input box (dotted); b_i(t) of the barriers given (computed by
``Trajectory.barrier_values``, one mapped CasADi call each); and a status timeline with
one row per event (QP solved, infeasible, failed, fallback, Remark 2, overlap).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from hocbf.core.bounds import InputBounds
from hocbf.plotting.style import (
    CASE_COLORS,
    INFEASIBLE_COLOR,
    PlotError,
    checked_axes,
    contiguous_spans,
    root_figure,
    step_values,
)
from hocbf.qp import QPStatus
from hocbf.sim.trajectory import Trajectory

# (key, label, colour) of each row of the status timeline, top to bottom
STATUS_ROWS = (
    ("optimal", "QP solved", "#0072B2"),
    ("infeasible", "infeasible", INFEASIBLE_COLOR),
    ("failed", "solver failed", "#7f7f7f"),
    ("fallback", "fallback input", "#E69F00"),
    ("remark2", "Remark 2", "#009E73"),
    ("overlap", "overlap", "#CC79A7"),
)


def status_events(traj: Trajectory) -> dict[str, np.ndarray]:
    """Per-step event masks, each (N,) bool, keyed as :data:`STATUS_ROWS`.

    ``remark2`` is True where ``info["remark2"]`` is True for any barrier (it may be one
    flag per step or an (N, k) array, NaN where a sub-filter was not active); ``fallback``
    reads ``info["fallback"]``; the others come from the step statuses.
    """
    status = traj.status
    events = {
        "optimal": np.array([s is QPStatus.OPTIMAL for s in status], dtype=bool),
        "infeasible": np.array([s is QPStatus.INFEASIBLE for s in status], dtype=bool),
        "failed": np.array([s is QPStatus.FAILED for s in status], dtype=bool),
        "overlap": np.array([s is QPStatus.OVERLAP for s in status], dtype=bool),
    }
    for key in ("fallback", "remark2"):
        events[key] = _flag(traj.info.get(key), traj.n_steps)
    return {key: events[key] for key, _, _ in STATUS_ROWS}


def plot_trajectory(
    traj: Trajectory,
    barriers: Any = None,
    bounds: InputBounds | tuple[Any, Any] | None = None,
    *,
    params: Sequence[Any] | None = None,
    state_labels: Sequence[str] | None = None,
    input_labels: Sequence[str] | None = None,
    axes: Sequence[Axes] | None = None,
    title: str | None = None,
) -> Figure:
    """States, inputs against their bounds, b_i(t) and the status timeline of a run.

    Args:
        traj: the run.
        barriers: an HOCBF or a sequence of them, drawn as b_i(t) with the zero line; no
            barrier panel when None.
        bounds: the input box drawn with the inputs: an :class:`InputBounds` (evaluated at
            every step time) or a (lower (q,), upper (q,)) pair; none drawn when None.
        params: one entry per barrier, passed to ``traj.barrier_values`` (None, a
            (n_params,) array or an (N + 1, n_params) array).
        state_labels, input_labels: legend labels (default ``x_1..``, ``u_1..``).
        axes: the panels to draw into, 3 (no barriers) or 4; a new figure when None.
        title: figure title.

    Returns:
        The Figure. Lines carry gids ``x:i``, ``u:i``, ``u_nom:i``, ``lower:i``,
        ``upper:i``, ``b:<name>`` (i from 1) and ``zero``; each timeline row is a
        collection with gid ``status:<key>`` and the row's tick label gives its count.
    """
    if not isinstance(traj, Trajectory):
        raise TypeError(f"plot_trajectory needs a hocbf.Trajectory, got {type(traj).__name__}")
    barrier_list = _as_list(barriers)
    if params is not None and len(params) != len(barrier_list):
        raise PlotError(
            f"params needs one entry per barrier ({len(barrier_list)}), got {len(params)}"
        )
    n_panels = 4 if barrier_list else 3
    if axes is None:
        heights = [3.0, 3.0, 2.5][: n_panels - 1] + [1.6]
        fig, grid = plt.subplots(
            n_panels,
            1,
            figsize=(8.0, 0.75 * sum(heights) + 0.6),
            sharex=True,
            layout="constrained",
            gridspec_kw={"height_ratios": heights},
        )
        panels = list(grid)
    else:
        panels = checked_axes(axes, n_panels, f"plot_trajectory with {len(barrier_list)} barriers")
        fig = root_figure(panels[0])
    _draw_states(panels[0], traj, state_labels)
    _draw_inputs(panels[1], traj, bounds, input_labels)
    if barrier_list:
        _draw_barriers(panels[2], traj, barrier_list, params)
    draw_status_timeline(panels[-1], traj)
    panels[-1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return fig


def draw_status_timeline(ax: Axes, traj: Trajectory) -> None:
    """One row per event of :func:`status_events`, spans over the steps where it holds."""
    t = np.asarray(traj.t, dtype=float)
    events = status_events(traj)
    labels = []
    for row, (key, label, color) in enumerate(STATUS_ROWS):
        mask = events[key]
        spans = [(t[a], t[b] - t[a]) for a, b in contiguous_spans(mask)]
        bars = ax.broken_barh(spans, (row - 0.35, 0.7), facecolors=color)
        bars.set_gid(f"status:{key}")
        labels.append(f"{label} ({int(mask.sum())})")
    ax.set_yticks(range(len(STATUS_ROWS)), labels, fontsize="small")
    ax.set_ylim(len(STATUS_ROWS) - 0.5, -0.5)
    ax.set_xlim(t[0], t[-1])
    ax.grid(True, axis="x", alpha=0.3)


def _draw_states(ax: Axes, traj: Trajectory, labels: Sequence[str] | None) -> None:
    n = traj.x.shape[1]
    labels = _labels(labels, n, "x", "state_labels")
    for i in range(n):
        ax.plot(traj.t, traj.x[:, i], color=_color(i), lw=1.4, label=labels[i], gid=f"x:{i + 1}")
    ax.set_ylabel("state")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", ncols=min(n, 4), loc="best")


def _draw_inputs(ax: Axes, traj: Trajectory, bounds: Any, labels: Sequence[str] | None) -> None:
    q = traj.u.shape[1]
    labels = _labels(labels, q, "u", "input_labels")
    lower, upper = _bounds_table(bounds, traj, q)
    for i in range(q):
        color = _color(i)
        tt, u = step_values(traj.t, traj.u[:, i])
        ax.plot(tt, u, color=color, lw=1.4, ds="steps-post", label=labels[i], gid=f"u:{i + 1}")
        _, u_nom = step_values(traj.t, traj.u_nom[:, i])
        nominal = f"{labels[i]} nominal"
        style: dict[str, Any] = {"color": color, "lw": 1.0, "ds": "steps-post"}
        ax.plot(tt, u_nom, "--", label=nominal, gid=f"u_nom:{i + 1}", **style)
        if lower is not None and upper is not None:
            for name, values in (("lower", lower[:, i]), ("upper", upper[:, i])):
                _, v = step_values(traj.t, values)
                box = f"{labels[i]} bounds" if name == "lower" else None
                ax.plot(tt, v, ":", label=box, gid=f"{name}:{i + 1}", **style)
    ax.set_ylabel("input")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", ncols=min(2 * q, 4), loc="best")


def _draw_barriers(ax: Axes, traj: Trajectory, barriers: list, params: Any) -> None:
    for i, barrier in enumerate(barriers):
        values = traj.barrier_values(barrier, None if params is None else params[i])
        name = str(getattr(barrier, "name", i + 1))
        ax.plot(traj.t, values, color=_color(i), lw=1.4, label=f"$b$ {name}", gid=f"b:{name}")
    ax.axhline(0.0, color="black", lw=0.8, gid="zero")
    ax.set_ylabel("barrier $b_i$")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best")


def _bounds_table(bounds: Any, traj: Trajectory, q: int) -> tuple[Any, Any]:
    """(N, q) lower and upper at the step times, or (None, None)."""
    if bounds is None:
        return None, None
    t = traj.t[:-1]
    if isinstance(bounds, InputBounds):
        if bounds.size != q:
            raise PlotError(f"bounds have {bounds.size} entries, the trajectory has {q} inputs")
        pairs = [bounds.at(float(ti)) for ti in (t if bounds.is_time_varying else t[:1])]
        lower = np.array([p[0] for p in pairs], dtype=float)
        upper = np.array([p[1] for p in pairs], dtype=float)
        return np.broadcast_to(lower, (len(t), q)), np.broadcast_to(upper, (len(t), q))
    try:
        lo, hi = (np.asarray(v, dtype=float).reshape(-1) for v in bounds)
    except (TypeError, ValueError) as exc:
        raise TypeError(
            f"bounds must be an InputBounds or a (lower, upper) pair, got {bounds!r}"
        ) from exc
    if lo.shape != (q,) or hi.shape != (q,):
        raise PlotError(f"bounds need lower and upper of length {q}, got {lo.shape}, {hi.shape}")
    return np.broadcast_to(lo, (len(t), q)), np.broadcast_to(hi, (len(t), q))


def _flag(values: Any, n_steps: int) -> np.ndarray:
    if values is None:
        return np.zeros(n_steps, dtype=bool)
    arr = np.asarray(values)
    if arr.dtype.kind in "fc":
        arr = np.nan_to_num(arr, nan=0.0) != 0
    return np.asarray(arr.astype(bool).reshape(n_steps, -1).any(axis=1))


def _as_list(barriers: Any) -> list:
    if barriers is None:
        return []
    if isinstance(barriers, (list, tuple)):
        return list(barriers)
    return [barriers]


def _labels(labels: Sequence[str] | None, n: int, symbol: str, what: str) -> list[str]:
    if labels is None:
        return [f"${symbol}_{{{i + 1}}}$" for i in range(n)]
    labels = list(labels)
    if len(labels) != n:
        raise PlotError(f"{what} needs {n} labels, got {len(labels)}")
    return labels


def _color(i: int) -> str:
    return CASE_COLORS[i % len(CASE_COLORS)]
