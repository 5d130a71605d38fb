"""Planar systems from a Trajectory: the 2-D path among disc obstacles, and a GIF.

Any system with a position in the plane qualifies: ``position=(i, j)`` names the two state
components drawn (a double integrator's (0, 1), a unicycle's (x, y)). The animation is
drawn by a user function, so it works for any planar body (a unicycle, an arm, a cart).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from PIL import Image

from hocbf.models.obstacles import Obstacle
from hocbf.plotting.style import INFEASIBLE_COLOR, OBSTACLE_FACE, PlotError, figure_and_axes
from hocbf.plotting.trajectory import status_events
from hocbf.sim.trajectory import Trajectory

GIF_COLORS = 96  # palette size shared by all frames
GIF_DPI = 80
Disc = tuple[Sequence[float], float]
Draw = Callable[[Axes, float, np.ndarray], Iterable[Artist] | None]


def frame_indices(n_samples: int, max_frames: int) -> np.ndarray:
    """min(max_frames, n_samples) sample indices spread uniformly, first and last included."""
    n = min(int(max_frames), int(n_samples))
    return np.unique(np.round(np.linspace(0, n_samples - 1, n)).astype(int))


def draw_obstacles(ax: Axes, obstacles: Sequence[Obstacle], label: str | None = "obstacle") -> None:
    """Shaded discs with a solid rim and their index (1-based, as b_1, b_2 in the paper)."""
    for i, obs in enumerate(obstacles):
        cx, cy = (float(v) for v in obs.center)
        r = float(obs.radius)
        ax.add_patch(
            Circle(
                (cx, cy),
                r,
                facecolor=OBSTACLE_FACE,
                edgecolor=OBSTACLE_FACE,
                alpha=0.3,
                lw=1.5,
                label=label if i == 0 else None,
                zorder=1,
            )
        )
        ax.add_patch(Circle((cx, cy), r, fill=False, edgecolor=OBSTACLE_FACE, lw=1.2, zorder=1))
        if len(obstacles) > 1:
            ax.annotate(
                f"{i + 1}",
                (cx + 0.71 * r, cy + 0.71 * r),
                xytext=(3, 3),
                textcoords="offset points",
                ha="left",
                va="bottom",
                fontsize=9,
                color=OBSTACLE_FACE,
                fontweight="bold",
                zorder=1,
            )


def plot_path(
    traj: Trajectory,
    position: tuple[int, int] = (0, 1),
    discs: Sequence[Disc] = (),
    *,
    ax: Axes | None = None,
    label: str = "path",
    color: str = "#0072B2",
) -> Figure:
    """The path (x_i(t), x_j(t)) with start, end, disc obstacles and marked failure steps.

    Args:
        traj: the run.
        position: the indices (i, j) of the planar position in the state.
        discs: obstacles as ``(center (2,), radius)`` pairs, in the position's units.
        ax: axes to draw into (a new figure when None). label, color: of the path line.

    Returns:
        The Figure; lines have gids ``path``, ``start``, ``end`` and ``infeasible`` (the
        positions at the start of infeasible or fallback steps), discs are patches.
    """
    xy = _positions(traj, position)
    obstacles = _obstacles(discs)
    fig, ax = figure_and_axes(ax, (5.5, 5.0))
    draw_obstacles(ax, obstacles)
    ax.plot(xy[:, 0], xy[:, 1], color=color, lw=1.6, label=label, gid="path", zorder=3)
    ax.plot(*xy[0], "o", color=color, ms=6, mfc="white", label="start", gid="start", zorder=4)
    ax.plot(*xy[-1], "s", color=color, ms=6, label="end", gid="end", zorder=4)
    events = status_events(traj)
    bad = np.flatnonzero(events["infeasible"] | events["fallback"])
    marked = f"infeasible / fallback ({bad.size})" if bad.size else None
    ax.plot(
        xy[bad, 0],
        xy[bad, 1],
        "x",
        color=INFEASIBLE_COLOR,
        ms=6,
        label=marked,
        gid="infeasible",
        zorder=5,
    )
    i, j = position
    ax.set_xlabel(f"$x_{{{i + 1}}}$")
    ax.set_ylabel(f"$x_{{{j + 1}}}$")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    return fig


def animate_planar(
    traj: Trajectory,
    draw: Draw,
    path: str | Path,
    *,
    position: tuple[int, int] | None = (0, 1),
    discs: Sequence[Disc] = (),
    limits: tuple[tuple[float, float], tuple[float, float]] | None = None,
    fps: int = 15,
    max_frames: int = 60,
    figsize: tuple[float, float] = (4.5, 4.5),
    dpi: int = GIF_DPI,
) -> Path:
    """Write a GIF of the run: ``draw(ax, t, x)`` draws the body at each frame.

    Frames are at most ``max_frames`` samples spread uniformly over the run (first and
    last included), so the GIF's cost does not grow with the number of steps. The scene
    (discs, the whole path faintly, axes) is drawn once; per frame, ``draw`` adds the
    body's artists, which are drawn with the path travelled so far and a clock onto the
    saved scene (blitting), collected by matplotlib's
    :class:`~matplotlib.animation.PillowWriter`, and removed again. The view is fixed:
    what ``draw`` adds does not rescale the axes.

    Args:
        traj: the run. draw: ``(ax, t [s], x (n,)) -> artists``, adding what it draws to
            ``ax`` (anything it adds is removed after the frame; returning the artists is
            optional).
        path: the GIF to write (parent folders are created).
        position: state indices of the planar position traced (None: no trace).
        discs: obstacles as ``(center (2,), radius)`` pairs.
        limits: ``((xmin, xmax), (ymin, ymax))``; default: the path and discs with a margin
            (without ``position``: required).
        fps: frames per second (integer >= 1). max_frames: upper bound on the frames (>= 1).
        figsize, dpi: size of each frame.

    Returns:
        The path written.
    """
    if not callable(draw):
        raise PlotError(f"draw must be a callable (ax, t, x) -> artists, got {draw!r}")
    if int(fps) != fps or fps < 1:
        raise PlotError(f"fps must be an integer >= 1, got {fps!r}")
    if int(max_frames) < 1:
        raise PlotError(f"max_frames must be >= 1, got {max_frames!r}")
    if position is None and limits is None:
        raise PlotError("animate_planar needs limits when position is None")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    obstacles = _obstacles(discs)
    xy = None if position is None else _positions(traj, position)

    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    canvas = FigureCanvasAgg(fig)  # a private Agg canvas: blitting works whatever the backend
    ax = fig.add_subplot()
    draw_obstacles(ax, obstacles)
    if xy is not None:
        ax.plot(xy[:, 0], xy[:, 1], color="0.6", lw=0.8, alpha=0.6)
    (xmin, xmax), (ymin, ymax) = limits or _limits(xy, obstacles)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_autoscale_on(False)  # what draw adds must not move the view
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    (trace,) = ax.plot([], [], color="#0072B2", lw=1.6, zorder=3, animated=True)
    clock = ax.text(
        0.02, 0.97, "", transform=ax.transAxes, va="top", family="monospace", animated=True
    )
    # Lay out and draw the static scene once; each frame restores it and draws only the
    # frame's artists (blitting): a full redraw per frame costs 5-10x more.
    canvas.draw()
    fig.set_layout_engine("none")
    background = canvas.copy_from_bbox(fig.bbox)

    writer = _BlittingPillowWriter(fps=int(fps))
    with writer.saving(fig, str(path), fig.dpi):
        for k in frame_indices(len(traj.t), max_frames):
            canvas.restore_region(background)
            before = set(ax.get_children())
            draw(ax, float(traj.t[k]), np.asarray(traj.x[k], dtype=float))
            added = [a for a in ax.get_children() if a not in before]
            if xy is not None:
                trace.set_data(xy[: k + 1, 0], xy[: k + 1, 1])
            clock.set_text(f"t = {traj.t[k]:6.2f} s")
            for artist in [*added, trace, clock]:
                ax.draw_artist(artist)
            writer.grab_canvas(canvas)
            for artist in added:
                artist.remove()
    return path


class _BlittingPillowWriter(PillowWriter):
    """PillowWriter taking frames from the blitted canvas instead of a full ``savefig``,
    and writing every frame with one shared palette (Pillow would quantise each frame on
    its own, which took most of the time)."""

    _frames: list[Image.Image]

    def grab_canvas(self, canvas: FigureCanvasAgg) -> None:
        size = canvas.get_width_height()
        rgba = Image.frombuffer("RGBA", size, canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
        self._frames.append(rgba.convert("RGB"))

    def finish(self) -> None:
        frames = self._frames
        # the palette is fitted on the first, middle and last frames side by side
        samples = [frames[0], frames[len(frames) // 2], frames[-1]]
        width, height = frames[0].size
        montage = Image.new("RGB", (width * len(samples), height))
        for i, frame in enumerate(samples):
            montage.paste(frame, (i * width, 0))
        palette = montage.quantize(
            colors=GIF_COLORS, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE
        )
        self._frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
        super().finish()


def _positions(traj: Trajectory, position: tuple[int, int]) -> np.ndarray:
    n = traj.x.shape[1]
    try:
        i, j = (int(v) for v in position)
    except (TypeError, ValueError) as exc:
        raise PlotError(f"position must be two state indices (i, j), got {position!r}") from exc
    if not (0 <= i < n and 0 <= j < n) or i == j:
        raise PlotError(
            f"position must be two distinct state indices in [0, {n}), got {position!r}"
        )
    return np.asarray(traj.x[:, [i, j]], dtype=float)


def _obstacles(discs: Sequence[Disc]) -> list[Obstacle]:
    out = []
    for k, disc in enumerate(discs):
        try:
            center, radius = disc
            cx, cy = (float(v) for v in center)
            r = float(radius)
        except (TypeError, ValueError) as exc:
            raise PlotError(f"discs[{k}] must be ((cx, cy), radius), got {disc!r}") from exc
        if not r > 0:
            raise PlotError(f"discs[{k}] needs a radius > 0, got {radius!r}")
        out.append(Obstacle((cx, cy), r))
    return out


def _limits(xy: Any, obstacles: list[Obstacle]) -> tuple[tuple[float, float], tuple[float, float]]:
    pts = [xy[np.all(np.isfinite(xy), axis=1)]]
    for obs in obstacles:
        c = np.asarray(obs.center, dtype=float)
        pts.append(np.array([c - obs.radius, c + obs.radius]))
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = float(max(hi - lo))
    half = 0.55 * span if span > 0 else 1.0  # a run at rest still gets a view
    mid = 0.5 * (lo + hi)
    return (mid[0] - half, mid[0] + half), (mid[1] - half, mid[1] + half)
