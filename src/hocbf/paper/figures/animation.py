"""An animated GIF of the arm moving among the obstacles, with the end-effector trace."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import numpy as np
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from PIL import Image

from hocbf.paper.scenarios.run_result import RunResult
from hocbf.plotting.planar import GIF_DPI, draw_obstacles, frame_indices
from hocbf.plotting.style import REFERENCE_COLOR, PlotError, method_style


class JointPositions(Protocol):
    """Anything that maps joint angles q to the (k, 2) positions of base, joints and tip."""

    def joint_positions(self, q: Any) -> np.ndarray: ...


def animate_arm(
    run: RunResult,
    path: str | Path,
    arm: JointPositions | None = None,
    fps: float = 20,
    max_frames: int = 120,
    ghost: RunResult | None = None,
) -> Path:
    """Write a GIF of ``run``'s arm (links, joints, end-effector trace) among its obstacles.

    Frames are ``min(max_frames, N + 1)`` samples of the run spread uniformly in time, so
    the GIF plays the whole run in ``n_frames / fps`` seconds whatever its length.

    Args:
        run: the RunResult; joint angles are ``run.trajectory.x[:, :3]``.
        path: where to write the GIF (parent folders are created).
        arm: the kinematics used to draw links (``joint_positions(q) -> (k, 2)``);
            default :class:`hocbf.models.PlanarArm3` with the paper's Table 1.
        fps: frames per second of the GIF (> 0).
        max_frames: upper bound on the number of frames (>= 1).
        ghost: another run (e.g. the unfiltered one) drawn faintly at the same times.

    Returns:
        The path written.
    """
    if not fps > 0:
        raise PlotError(f"fps must be > 0, got {fps!r}")
    if int(max_frames) < 1:
        raise PlotError(f"max_frames must be >= 1, got {max_frames!r}")
    if arm is None:
        from hocbf.models.planar_arm import PlanarArm3  # the default model, only when needed

        arm = PlanarArm3()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    t = np.asarray(run.trajectory.t, dtype=float)
    frames = frame_indices(len(t), max_frames)
    links = _links(arm, run, frames)
    ee = np.asarray(run.ee, dtype=float)
    ghost_frames = ghost_links = ghost_ee = None
    if ghost is not None:
        t_ghost = np.asarray(ghost.trajectory.t, dtype=float)
        ghost_frames = np.clip(np.searchsorted(t_ghost, t[frames]), 0, len(t_ghost) - 1)
        ghost_links = _links(arm, ghost, ghost_frames)
        ghost_ee = np.asarray(ghost.ee, dtype=float)

    # A private Agg canvas (not pyplot): blitting needs Agg whatever the user's backend.
    fig = Figure(figsize=(5.0, 5.0), dpi=GIF_DPI, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    style = method_style(run.method)
    ref = np.asarray(run.ee_ref, dtype=float)
    draw_obstacles(ax, run.obstacles)
    ax.plot(ref[:, 0], ref[:, 1], "--", color=REFERENCE_COLOR, lw=0.9)
    legend = [
        Line2D([], [], color=style.color, lw=1.8, label=style.label),
        Line2D([], [], linestyle="--", color=REFERENCE_COLOR, lw=0.9, label="reference"),
    ]
    # Moving artists are "animated": left out of the static background, drawn per frame.
    moving: list[Artist] = []
    if ghost is not None:
        gstyle = method_style(ghost.method)
        (ghost_arm,) = ax.plot(
            [], [], "-o", color=gstyle.color, lw=2.5, ms=4, alpha=0.3, animated=True
        )
        (ghost_trace,) = ax.plot([], [], color=gstyle.color, lw=1.2, alpha=0.45, animated=True)
        moving += [ghost_trace, ghost_arm]
        legend.append(
            Line2D([], [], color=gstyle.color, lw=1.2, alpha=0.45, label=f"{gstyle.label} (faint)")
        )
    (trace,) = ax.plot([], [], color=style.color, lw=1.8, zorder=3, animated=True)
    (arm_line,) = ax.plot(
        [], [], "-o", color="0.15", lw=3.0, ms=5, mfc="white", zorder=4, animated=True
    )
    clock = ax.text(
        0.02, 0.97, "", transform=ax.transAxes, va="top", family="monospace", animated=True
    )
    moving += [trace, arm_line, clock]
    every = [links.reshape(-1, 2), ee, ref]
    if ghost_links is not None:
        every.append(ghost_links.reshape(-1, 2))
    _set_limits(ax, np.concatenate(every), run)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{run.scenario}: {style.label}", fontsize="medium")
    ax.legend(handles=legend, loc="lower left", fontsize="x-small", framealpha=0.9)

    # Lay out and draw the static scene once, then per frame restore it and draw only
    # the moving artists (blitting): 5-10x faster than a full redraw per frame.
    canvas.draw()
    fig.set_layout_engine("none")
    background = canvas.copy_from_bbox(fig.bbox)
    size = canvas.get_width_height()
    images = []
    for i, k in enumerate(frames):
        canvas.restore_region(background)
        arm_line.set_data(links[i, :, 0], links[i, :, 1])
        trace.set_data(ee[: k + 1, 0], ee[: k + 1, 1])
        clock.set_text(f"t = {t[k]:6.2f} s")
        if ghost_links is not None and ghost_ee is not None and ghost_frames is not None:
            ghost_arm.set_data(ghost_links[i, :, 0], ghost_links[i, :, 1])
            j = ghost_frames[i] + 1
            ghost_trace.set_data(ghost_ee[:j, 0], ghost_ee[:j, 1])
        for artist in moving:
            ax.draw_artist(artist)
        rgba = Image.frombuffer("RGBA", size, canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
        images.append(rgba.convert("RGB"))
    # What matplotlib's PillowWriter.finish does, without its full redraw per frame.
    images[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=int(1000 / fps),
        loop=0,
    )
    return path


def _links(arm: JointPositions, run: RunResult, frames: np.ndarray) -> np.ndarray:
    """(n_frames, k, 2) joint positions of ``run`` at the sample indices ``frames``."""
    x = np.asarray(run.trajectory.x, dtype=float)
    return np.stack([np.asarray(arm.joint_positions(x[k, :3]), dtype=float) for k in frames])


def _set_limits(ax: Any, points: np.ndarray, run: RunResult) -> None:
    pts = [points[np.all(np.isfinite(points), axis=1)]]
    for obs in run.obstacles:
        c, r = np.asarray(obs.center, dtype=float), float(obs.radius)
        pts.append(np.array([c - r, c + r]))
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    half = 0.5 * float(max(hi - lo)) * 1.1 + 1e-6
    mid = 0.5 * (lo + hi)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
