"""A disc obstacle in the plane: what scenarios, studies and planar figures share."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Obstacle:
    """A disc the end effector must stay out of: centre (x, y) [m], radius [m]."""

    center: tuple[float, float]
    radius: float
