"""A nominal controller from a plain CasADi expression u = law(t, x[, r(t)])."""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.symbolic import as_vector
from hocbf.errors import DimensionError

Reference = Callable[[float], Any] | tuple[Any, Any]


class Compilable:
    """A memoryless nominal controller u = law(t, x, r(t)) that ``hocbf.rollout`` compiles.

    The law is written once with CasADi ops. ``hocbf.simulate`` calls it numerically as
    ``(t, x) -> u``; ``hocbf.rollout`` puts it in the compiled step through the protocol
    :class:`hocbf.sim.compiled_step.CompilableController`: the time t and the reference
    r(t) are time-only, so :meth:`schedule` tabulates them at the step times and
    :meth:`compiled_step` reads them from the schedule row. Both paths evaluate the same
    Function on the same numbers.

    Args:
        law: ``law(t, x)`` or, with a reference, ``law(t, x, r)``, taking CasADi symbols
            t (1,), x (n_states,), r (n_reference,) and returning u (n_controls,); or a
            ``casadi.Function`` with those inputs.
        n_states, n_controls: n and q of the system the controller drives.
        reference: optional time-only signal fed to the law: a table ``(times (K,),
            values (K, p))`` interpolated linearly (held constant outside the times), or a
            callable t [s] -> (p,) array.
        name: the Function's name (used in messages and in :meth:`cache_key`).

    Example:
        ``Compilable(lambda t, x: ca.fmin(ca.fmax(-2 * x[0] - 3 * x[1], -1), 1), 2, 1)``
    """

    def __init__(
        self,
        law: Callable[..., Any] | ca.Function,
        n_states: int,
        n_controls: int,
        reference: Reference | None = None,
        name: str = "nominal_law",
    ) -> None:
        for what, value in (("n_states", n_states), ("n_controls", n_controls)):
            if int(value) != value or value < 1:
                raise ValueError(f"{what} must be an integer >= 1, got {value!r}")
        self.n_states, self.n_controls = int(n_states), int(n_controls)
        self.name = name
        self._table: tuple[np.ndarray, np.ndarray] | None = None
        self._reference_fn: Callable[[float], Any] | None = None
        if reference is None:
            self.n_reference = 0
        elif callable(reference):
            self._reference_fn = reference
            self.n_reference = np.asarray(reference(0.0), dtype=float).size
        else:
            self._table = _checked_table(reference)
            self.n_reference = self._table[1].shape[1]
        self.function = self._build(law)

    def _build(self, law: Callable[..., Any] | ca.Function) -> ca.Function:
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", self.n_states)
        r = ca.SX.sym("r", self.n_reference)
        args = (t, x, r) if self.n_reference else (t, x)
        if isinstance(law, ca.Function):
            if law.n_in() != len(args):
                raise DimensionError(
                    f"law Function '{law.name()}' has {law.n_in()} inputs; expected "
                    f"{len(args)}: (t, x{', r' if self.n_reference else ''})"
                )
            u = law(*args)
            u = u[0] if isinstance(u, (list, tuple)) else u
        elif callable(law):
            u = law(*args)
        else:
            raise TypeError(f"law must be a callable or a casadi.Function, got {law!r}")
        try:
            u_sx = ca.vec(ca.SX(u))
        except (NotImplementedError, TypeError, RuntimeError) as exc:
            raise TypeError(
                f"law must return a CasADi expression of its symbols, got {type(u).__name__}"
            ) from exc
        if u_sx.shape != (self.n_controls, 1):
            raise DimensionError(
                f"law returned {u_sx.shape[0]} input(s); the controller has n_controls="
                f"{self.n_controls}"
            )
        try:
            return ca.Function(self.name, [t, x, r], [u_sx], ["t", "x", "r"], ["u"])
        except RuntimeError as exc:  # e.g. a symbol from outside the law's arguments
            raise ValueError(f"law must depend only on (t, x, r): {exc}") from exc

    # -- numeric (hocbf.simulate and the rollout's Python steps) -------------------------
    def __call__(self, t: float, x: Any) -> np.ndarray:
        """u (n_controls,) at time t [s] and state x (n_states,)."""
        xv = as_vector(x, self.n_states, "x")
        r = self.reference_at(np.array([float(t)]))[0]
        return np.asarray(self.function(float(t), xv, r), dtype=float).reshape(-1)

    def reference_at(self, t: np.ndarray) -> np.ndarray:
        """r at every time in t (N,): (N, n_reference)."""
        t = np.asarray(t, dtype=float).reshape(-1)
        if self._table is not None:
            times, values = self._table
            return np.column_stack([np.interp(t, times, v) for v in values.T])
        if self._reference_fn is not None:
            rows = [np.asarray(self._reference_fn(float(ti)), dtype=float) for ti in t]
            return np.array(rows).reshape(len(t), self.n_reference)
        return np.zeros((len(t), 0))

    # -- compiled (hocbf.rollout): the CompilableController protocol ---------------------
    def initial_state(self) -> np.ndarray:
        """The law is memoryless: an empty controller state."""
        return np.zeros(0)

    def schedule(self, t: np.ndarray) -> np.ndarray:
        """(N, 1 + n_reference) rows [t, r(t)] at the step times t (N,)."""
        t = np.asarray(t, dtype=float).reshape(-1)
        return np.column_stack([t, self.reference_at(t)])

    def compiled_step(self, x: ca.SX, z: ca.SX, w: ca.SX, dt: float) -> tuple[ca.SX, ca.SX]:
        """(u_nom, z) from the law at t = w[0], r = w[1:]; z (empty) is passed through."""
        return self.function(w[0], x, w[1:]), z

    def cache_key(self) -> tuple:
        """A hashable value equal for controllers that compile to the same step.

        The digest of the serialised law Function plus the reference (table bytes; a
        callable reference by identity, since its numbers cannot be read off it).
        """
        # the serialised law is hashed once per Function (tens of us; every rollout asks)
        memo = self.__dict__.get("_digest")
        if memo is None or memo[0] is not self.function:
            text = self.function.serialize().encode()
            memo = self._digest = (self.function, hashlib.sha256(text).hexdigest())
        digest = memo[1]
        if self._table is not None:
            table = b"".join(a.tobytes() + str(a.shape).encode() for a in self._table)
            ref: tuple = ("table", hashlib.sha256(table).hexdigest())
        elif self._reference_fn is not None:
            ref = ("callable", id(self._reference_fn))
        else:
            ref = ()
        return ("Compilable", digest, self.n_states, self.n_controls, ref)

    def __repr__(self) -> str:
        return (
            f"Compilable(name={self.name!r}, n_states={self.n_states}, "
            f"n_controls={self.n_controls}, n_reference={self.n_reference})"
        )


def _checked_table(reference: Any) -> tuple[np.ndarray, np.ndarray]:
    try:
        times, values = reference
    except (TypeError, ValueError) as exc:
        raise TypeError(
            "reference must be a callable t -> r or a table (times (K,), values (K, p)), "
            f"got {type(reference).__name__}"
        ) from exc
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    if times.ndim != 1 or times.size < 1 or values.shape[0] != times.size:
        raise DimensionError(
            f"reference table needs times (K,) and values (K, p) with the same K, got "
            f"{times.shape} and {values.shape}"
        )
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
        raise ValueError("reference table holds non-finite numbers")
    if np.any(np.diff(times) <= 0):
        raise ValueError("reference table times must be strictly increasing [s]")
    return times.copy(), values.copy()
