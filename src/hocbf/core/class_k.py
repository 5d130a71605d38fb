"""Extended class-K functions alpha(s), usable on CasADi symbols and on numbers alike."""

from __future__ import annotations

import contextlib
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from hocbf.errors import ArgumentTypeError, ClassKError

# Sample points of check_class_k: 41 points on [-10, 10] (0 among them), plus a few
# small magnitudes where a badly written alpha most often breaks (e.g. s**2 near 0).
CHECK_GRID = np.unique(np.concatenate((np.linspace(-10.0, 10.0, 41), [-1e-3, 1e-3, -0.1, 0.1])))


def _symbolic(s: Any) -> bool:
    return isinstance(s, (ca.SX, ca.MX, ca.DM))


def _positive(name: str, value: Any) -> float:
    """``value`` as a float > 0, or ArgumentTypeError (not a real number) / ClassKError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ArgumentTypeError(
            f"{name} must be a real number > 0, got {value!r} ({type(value).__name__})"
        )
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ClassKError(f"{name} must be a finite number > 0, got {value!r}")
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


def check_class_k(alpha: Any, name: str = "alpha") -> Any:
    """Check that ``alpha`` behaves as an extended class-K function; raise otherwise.

    An extended class-K function is continuous, strictly increasing and zero at zero.
    That cannot be proven for an arbitrary callable, so it is checked at the sample
    points :data:`CHECK_GRID` (41 points on [-10, 10] plus +-0.1, +-1e-3):

    * ``alpha`` is callable and ``alpha(s)`` for a float s is a finite real number;
    * ``alpha(0) == 0`` (to 1e-12 times the largest sampled magnitude);
    * the sampled values are strictly increasing;
    * ``alpha(ca.SX.sym("s"))`` returns a scalar SX expression (the filters differentiate
      it symbolically) that evaluates to the numeric values at the grid (rel. 1e-9).

    Args:
        alpha: the candidate, e.g. :class:`Linear`, :class:`Power` or a lambda.
        name: the argument's name for messages (e.g. ``"alpha_F"``, ``"alphas[1]"``).

    Raises:
        ArgumentTypeError: not callable, or a value is not a real number.
        ClassKError: not zero at zero, not increasing, not finite, or fails on SX.
    """
    if not callable(alpha):
        raise ArgumentTypeError(
            f"{name} must be an extended class-K function (a callable s -> alpha(s), e.g. "
            f"hocbf.Linear(2.0)), got {alpha!r} ({type(alpha).__name__})"
        )
    values = np.array([_numeric_value(alpha, float(s), name) for s in CHECK_GRID])
    zero = float(values[np.flatnonzero(CHECK_GRID == 0.0)[0]])
    if abs(zero) > 1e-12 * max(1.0, float(np.abs(values).max())):
        raise ClassKError(f"{name} must satisfy alpha(0) = 0 (class K), got alpha(0) = {zero!r}")
    steps = np.diff(values)
    if not (steps > 0).all():
        i = int(np.flatnonzero(~(steps > 0))[0])
        a, b = CHECK_GRID[i], CHECK_GRID[i + 1]
        raise ClassKError(
            f"{name} must be strictly increasing (class K), got alpha({a:g}) = "
            f"{float(values[i])!r} >= alpha({b:g}) = {float(values[i + 1])!r}"
        )
    _check_symbolic(alpha, name, values)
    return alpha


def _numeric_value(alpha: Callable[[Any], Any], s: float, name: str) -> float:
    try:
        out = alpha(s)
    except Exception as err:  # the user's function: any failure is reported, named
        raise ClassKError(f"{name}({s:g}) raised {type(err).__name__}: {err}") from err
    if isinstance(out, (ca.SX, ca.MX, ca.DM)):
        # a symbolic result for a number stays as it is and is reported below
        with contextlib.suppress(Exception):
            out = float(ca.DM(out)) if not isinstance(out, ca.MX) else out
    if isinstance(out, (bool, np.bool_)) or not isinstance(out, (numbers.Real, np.ndarray)):
        raise ArgumentTypeError(f"{name}({s:g}) must be a real number, got {out!r}")
    arr = np.asarray(out, dtype=float)
    if arr.size != 1:
        raise ClassKError(f"{name}({s:g}) must be a scalar, got shape {arr.shape}")
    value = float(arr.reshape(()))
    if not math.isfinite(value):
        raise ClassKError(f"{name}({s:g}) must be finite, got {value!r}")
    return value


def _check_symbolic(alpha: Callable[[Any], Any], name: str, values: np.ndarray) -> None:
    s = ca.SX.sym("s")
    try:
        expr = alpha(s)
    except Exception as err:  # e.g. math.tanh on a symbol
        raise ClassKError(
            f"{name} must accept a CasADi SX symbol (use casadi operations, not math/numpy "
            f"ones), but {name}(SX) raised {type(err).__name__}: {err}"
        ) from err
    if isinstance(expr, (int, float, np.floating, np.integer)):
        expr = ca.SX(float(expr))
    if not isinstance(expr, ca.SX) or expr.shape != (1, 1):
        raise ClassKError(
            f"{name}(SX) must return a scalar casadi.SX expression, got {type(expr).__name__}"
            f"{'' if not hasattr(expr, 'shape') else f' of shape {expr.shape}'}"
        )
    fn = ca.Function("class_k_check", [s], [expr])
    symbolic = np.array([float(fn(v)) for v in CHECK_GRID])
    scale = max(1.0, float(np.abs(values).max()))
    if not np.allclose(symbolic, values, rtol=1e-9, atol=1e-12 * scale, equal_nan=False):
        i = int(np.argmax(np.abs(symbolic - values)))
        raise ClassKError(
            f"{name} gives different values on numbers and on CasADi symbols: at "
            f"s = {CHECK_GRID[i]:g}, {float(values[i])!r} vs {float(symbolic[i])!r}"
        )
