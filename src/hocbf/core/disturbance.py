"""A bounded disturbance the filter must reject: its admissible set and worst-case rate.

Matched (``matched=True``): x' = f(x) + g(x) (u + d), d (q,), |d_i| <= bound_i (torque
level for a robot). Unmatched: x' = f(x) + g(x) u + d, d (n,), |d_j| <= bound_j.

The one quantity every robust row needs is the worst case over the admissible d of the
part of a scalar's time derivative that d contributes: for h(x),

    matched:    min_d  L_g h . d = -|L_g h| . bound,
    unmatched:  min_d  grad h . d = -|grad h| . bound

(a box: each component picks its own sign). With ``estimated=True`` the filter reads an
estimate d_hat and an error bound e at run time (the parameter block
:data:`DISTURBANCE_BLOCK` = [d_hat (m), e (m)]); d = d_hat + err with |err_i| <= e_i, and the
worst case is v . d_hat - |v| . e.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.system import ControlAffineSystem
from hocbf.errors import ArgumentTypeError, DimensionError

DISTURBANCE_BLOCK = "disturbance"
"""Name of the runtime parameter block [d_hat (m), e_bound (m)] of an estimated disturbance."""


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ArgumentTypeError(f"Disturbance: {name} must be True or False, got {value!r}")
    return bool(value)


class Disturbance:
    """A bounded disturbance: ``Disturbance(bound, matched=True, estimated=False)``.

    Args:
        bound: (m,) finite, >= 0: |d_i| <= bound_i; m = n_controls (matched, in the units
            of u) or n_states (unmatched, in the units of x'). A scalar is one entry.
        matched: True for d in the input channel, x' = f + g (u + d); False for
            x' = f + g u + d.
        estimated: True: the rows use an estimate d_hat and its error bound e, read from
            the runtime parameter block ``"disturbance"`` = [d_hat (m), e (m)] (an
            observer fills it); ``bound`` then only states the size and the admissible set.
    """

    def __init__(self, bound: Any, matched: bool = True, estimated: bool = False) -> None:
        try:
            arr = np.array(bound, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ArgumentTypeError(
                f"Disturbance: bound must be a 1-D array of numbers >= 0, got {bound!r}"
            ) from None
        if arr.size == 0:
            raise DimensionError("Disturbance: bound must have at least one entry")
        if not np.isfinite(arr).all() or (arr < 0).any():
            raise ValueError(
                f"Disturbance: bound must be finite and >= 0 in every entry, got {arr.tolist()}"
            )
        self.bound = arr
        self.bound.setflags(write=False)
        self.matched = _flag("matched", matched)
        self.estimated = _flag("estimated", estimated)

    @property
    def size(self) -> int:
        """m: the number of disturbance components."""
        return self.bound.size

    def check(self, system: ControlAffineSystem) -> Disturbance:
        """This disturbance, or a DimensionError when its size does not fit ``system``."""
        want = system.n_controls if self.matched else system.n_states
        if self.size != want:
            kind = "matched: n_controls" if self.matched else "unmatched: n_states"
            raise DimensionError(
                f"Disturbance bound has {self.size} entries, system '{system.name}' needs "
                f"{want} ({kind})"
            )
        return self

    def worst(self, v: ca.SX, w: Any) -> ca.SX:
        """min over the admissible d of v . d, for v (1, m); ``w`` = [d_hat; e] (2m,)
        (symbols of the parameter block, or :meth:`values` when not estimated)."""
        m = self.size
        v = ca.reshape(v, m, 1)
        d_hat, e = w[:m], w[m:]
        spread = -ca.dot(ca.fabs(v), ca.fabs(e))  # |e|: a negative bound never helps
        return spread if not self.estimated else ca.dot(v, d_hat) + spread

    def values(self) -> ca.DM:
        """[d_hat; e] = [0; bound]: the block's meaning when nothing is estimated."""
        return ca.DM(np.concatenate([np.zeros(self.size), self.bound]))

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Disturbance)
            and np.array_equal(self.bound, other.bound)
            and (self.matched, self.estimated) == (other.matched, other.estimated)
        )

    def __hash__(self) -> int:
        return hash((tuple(self.bound), self.matched, self.estimated))

    def __repr__(self) -> str:
        extra = "" if self.matched else ", matched=False"
        extra += ", estimated=True" if self.estimated else ""
        return f"Disturbance(bound={self.bound.tolist()}{extra})"
