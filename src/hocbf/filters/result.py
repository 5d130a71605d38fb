"""The value every safety filter returns, and the shared infeasibility policy."""

from __future__ import annotations

import enum
from collections.abc import Callable
from typing import Any

import numpy as np

from hocbf.core.options import parse_option
from hocbf.qp import QPStatus


class OnInfeasible(enum.Enum):
    """What a filter does when its QP is certified infeasible (or the solver fails)."""

    FALLBACK = "fallback"  # return the least-violating bounded input, status says so
    RAISE = "raise"  # raise InfeasibleQPError carrying the QP

    @classmethod
    def parse(cls, value: OnInfeasible | str) -> OnInfeasible:
        return parse_option(cls, value, "on_infeasible")


class FilterResult:
    """One control step of a safety filter.

    Attributes:
        u: the input to apply, shape (n_controls,), always inside the input bounds.
        status: ``QPStatus.OPTIMAL`` (verified solution), ``INFEASIBLE`` (certified; ``u``
            is the fallback), ``FAILED`` (the solver misbehaved; ``u`` is the fallback) or
            ``NOT_ACTIVE`` (no QP was needed; ``u`` is the nominal input).
        info: dict of diagnostics, e.g. ``residual``, ``fallback``, ``worst_violation``,
            ``b`` (docs/diagnostics.md). A filter's step decodes it on first access, so a
            control loop that reads only ``u`` and ``status`` does not pay for it.
    """

    __slots__ = ("u", "status", "_info", "_decode", "_args")

    def __init__(self, u: np.ndarray, status: QPStatus, info: dict[str, Any] | None = None):
        self.u, self.status = u, status
        self._info = {} if info is None else info
        self._decode: Callable[..., dict[str, Any]] | None = None
        self._args: tuple = ()

    @classmethod
    def deferred(
        cls, u: np.ndarray, status: QPStatus, decode: Callable[..., dict[str, Any]],
        args: tuple = (),
    ) -> FilterResult:  # fmt: skip
        """A result whose ``info`` is ``decode(*args)``, called once, on first access (the
        arguments are kept, not bound into a partial: a step makes one result per call)."""
        result = cls.__new__(cls)
        result.u, result.status, result._info = u, status, None
        result._decode, result._args = decode, args
        return result

    @property
    def info(self) -> dict[str, Any]:
        if self._info is None:
            self._info = self._decode(*self._args)  # type: ignore[misc]
            self._decode, self._args = None, ()
        return self._info

    def __repr__(self) -> str:
        return f"FilterResult(u={self.u!r}, status={self.status}, info={self.info!r})"
