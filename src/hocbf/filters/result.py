"""The value every safety filter returns, and the shared infeasibility policy."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hocbf.qp import QPStatus


class OnInfeasible(enum.Enum):
    """What a filter does when its QP is certified infeasible (or the solver fails)."""

    FALLBACK = "fallback"  # return the least-violating bounded input, status says so
    RAISE = "raise"  # raise InfeasibleQPError carrying the QP

    @classmethod
    def parse(cls, value: OnInfeasible | str) -> OnInfeasible:
        if isinstance(value, cls):
            return value
        for member in cls:
            if value == member.value:
                return member
        raise ValueError(f"on_infeasible must be one of {[m.value for m in cls]}, got {value!r}")


@dataclass(frozen=True)
class FilterResult:
    """One control step of a safety filter.

    Attributes:
        u: the input to apply, shape (n_controls,), always inside the input bounds.
        status: ``QPStatus.OPTIMAL`` (verified solution), ``INFEASIBLE`` (certified; ``u``
            is the fallback), ``FAILED`` (the solver misbehaved; ``u`` is the fallback) or
            ``NOT_ACTIVE`` (no QP was needed; ``u`` is the nominal input).
        info: diagnostics, e.g. ``residual``, ``fallback``, ``worst_violation``, ``b``.
    """

    u: np.ndarray
    status: QPStatus
    info: dict[str, Any] = field(default_factory=dict)
