"""Extended class-K functions alpha(s), usable on CasADi symbols and on numbers alike."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np


def _symbolic(s: Any) -> bool:
    return isinstance(s, (ca.SX, ca.MX, ca.DM))


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return value


@dataclass(frozen=True)
class Linear:
    """alpha(s) = gain * s, gain > 0 (units: 1/s when s is a barrier value per second)."""

    gain: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "gain", _positive("Linear gain", self.gain))

    def __call__(self, s: Any) -> Any:
        return self.gain * s

    def derivative(self, s: Any) -> Any:
        """d alpha / ds at s."""
        return self.gain + 0 * s


@dataclass(frozen=True)
class Power:
    """alpha(s) = gain * sign(s) * |s|**exponent, gain > 0, exponent > 0.

    For exponent < 1 the derivative is unbounded at s = 0; the HOCBF chain differentiates
    alpha_i (m - i) times, so choose exponent >= 1 for inner terms of high-order chains.
    """

    gain: float
    exponent: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "gain", _positive("Power gain", self.gain))
        object.__setattr__(self, "exponent", _positive("Power exponent", self.exponent))

    def __call__(self, s: Any) -> Any:
        if _symbolic(s):
            return self.gain * ca.sign(s) * ca.fabs(s) ** self.exponent
        return self.gain * np.sign(s) * np.abs(s) ** self.exponent

    def derivative(self, s: Any) -> Any:
        """d alpha / ds at s (inf at s = 0 when exponent < 1)."""
        if _symbolic(s):
            return self.gain * self.exponent * ca.fabs(s) ** (self.exponent - 1)
        return self.gain * self.exponent * np.abs(s) ** (self.exponent - 1)


ClassK = Linear | Power


_GRID = np.linspace(-10.0, 10.0, 41)


def check_class_k(alpha: Any, name: str) -> Any:
    """``alpha`` if it is an extended class-K function at sample points, else an error.

    Checked: callable on numbers and on a CasADi SX symbol (giving SX), alpha(0) = 0,
    finite and strictly increasing on 41 points in [-10, 10].
    """
    if not callable(alpha):
        raise TypeError(
            f"{name} must be a class-K function (e.g. hocbf.Linear(1.0)), got {alpha!r}"
        )
    try:
        values = np.array([float(alpha(s)) for s in _GRID])
        sym = alpha(ca.SX.sym("s"))
    except Exception as err:  # a user callable: any failure means it is not usable here
        raise TypeError(
            f"{name} must accept numbers and CasADi SX symbols, and {alpha!r} failed: {err}"
        ) from err
    if not isinstance(sym, (ca.SX, float, int)):
        raise TypeError(f"{name} must give a CasADi SX expression for an SX argument")
    if not np.isfinite(values).all() or float(alpha(0.0)) != 0.0:
        raise ValueError(f"{name} must be finite with alpha(0) = 0, got {alpha!r}")
    if not np.all(np.diff(values) > 0):
        raise ValueError(f"{name} must be strictly increasing (class K), got {alpha!r}")
    return alpha
