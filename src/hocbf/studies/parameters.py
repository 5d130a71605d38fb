"""A study's randomised quantities: each family parameter with its domain, and the
distributions a spec may give it (fixed, uniform, normal with optional truncation, choice,
or a grid axis).

A distribution samples from a ``numpy.random.Generator``; :meth:`support` is what it can
draw, which the spec checks against the parameter's domain before any rollout runs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

Number = float | int


@dataclass(frozen=True)
class Domain:
    """The values a parameter accepts: an interval, each end open or closed."""

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False

    def contains(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def accepts_low(self, low: float) -> bool:
        """Whether an interval starting at ``low`` (maybe -inf) starts inside the domain."""
        if self.low == -math.inf:
            return True
        return low > self.low or (low == self.low and not self.low_open)

    def accepts_high(self, high: float) -> bool:
        """Whether an interval ending at ``high`` (maybe +inf) ends inside the domain."""
        if self.high == math.inf:
            return True
        return high < self.high or (high == self.high and not self.high_open)

    def describe(self) -> str:
        lo = "" if self.low == -math.inf else f"{'>' if self.low_open else '>='} {self.low:g}"
        hi = "" if self.high == math.inf else f"{'<' if self.high_open else '<='} {self.high:g}"
        return " and ".join(p for p in (lo, hi) if p) or "any finite number"


POSITIVE = Domain(0.0, math.inf, low_open=True)
NON_NEGATIVE = Domain(0.0)
REAL = Domain()


@dataclass(frozen=True)
class Parameter:
    """One input of a family: name, default, unit, meaning and accepted values.

    ``integer`` parameters take a fixed value or a choice of integers only.
    """

    name: str
    default: Number
    unit: str
    description: str
    domain: Domain = REAL
    integer: bool = False


@dataclass(frozen=True)
class Fixed:
    value: Number

    def sample(self, rng: np.random.Generator) -> Number:
        return self.value

    def canonical(self) -> dict[str, Any]:
        return {"distribution": "fixed", "value": self.value}


@dataclass(frozen=True)
class Uniform:
    low: float
    high: float

    def sample(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))

    def support(self) -> tuple[float, float]:
        return self.low, self.high

    def canonical(self) -> dict[str, Any]:
        return {"distribution": "uniform", "low": self.low, "high": self.high}


@dataclass(frozen=True)
class Normal:
    """N(mean, std^2), truncated to [low, high] when either end is finite."""

    mean: float
    std: float
    low: float = -math.inf
    high: float = math.inf

    def sample(self, rng: np.random.Generator) -> float:
        if math.isinf(self.low) and math.isinf(self.high):
            return float(rng.normal(self.mean, self.std))
        from scipy.stats import truncnorm  # on demand: scipy.stats takes 1-2 s to import

        a, b = (self.low - self.mean) / self.std, (self.high - self.mean) / self.std
        return float(truncnorm.ppf(rng.random(), a, b, loc=self.mean, scale=self.std))

    def support(self) -> tuple[float, float]:
        return self.low, self.high

    def mass(self) -> float:
        """Probability of [low, high] under the untruncated N(mean, std^2)."""
        from scipy.special import ndtr

        a, b = (self.low - self.mean) / self.std, (self.high - self.mean) / self.std
        if a > 0:  # upper tail: survival functions keep the precision
            return float(ndtr(-a) - ndtr(-b))
        return float(ndtr(b) - ndtr(a))

    def canonical(self) -> dict[str, Any]:
        out: dict[str, Any] = {"distribution": "normal", "mean": self.mean, "std": self.std}
        if not math.isinf(self.low):
            out["low"] = self.low
        if not math.isinf(self.high):
            out["high"] = self.high
        return out


@dataclass(frozen=True)
class Choice:
    """One of ``values``, each with probability 1 / len(values)."""

    options: tuple[Number, ...]

    def sample(self, rng: np.random.Generator) -> Number:
        return self.options[int(rng.integers(len(self.options)))]

    def canonical(self) -> dict[str, Any]:
        return {"distribution": "choice", "values": list(self.options)}


@dataclass(frozen=True)
class Grid:
    """One axis of a full-factorial grid: rollout i takes the value of grid point
    ``i mod (the product of every axis's size)`` (:func:`grid_point`), drawing nothing."""

    options: tuple[Number, ...]

    def canonical(self) -> dict[str, Any]:
        return {"distribution": "grid", "values": list(self.options)}


Distribution = Fixed | Uniform | Normal | Choice | Grid


def grid_size(parameters: Mapping[str, Distribution]) -> int:
    """Points of the grid the ``Grid`` parameters span (1: none)."""
    return math.prod(len(d.options) for d in parameters.values() if isinstance(d, Grid))


def grid_point(parameters: Mapping[str, Distribution], index: int) -> dict[str, Number]:
    """The grid values of rollout ``index``: axes in name order, the last varying fastest
    (as ``itertools.product``), the grid repeated every :func:`grid_size` rollouts."""
    axes = [(n, d.options) for n, d in sorted(parameters.items()) if isinstance(d, Grid)]
    out: dict[str, Number] = {}
    rest = index % grid_size(parameters)
    for name, options in reversed(axes):
        rest, k = divmod(rest, len(options))
        out[name] = options[k]
    return out
