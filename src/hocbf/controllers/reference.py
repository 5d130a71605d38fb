"""A smooth point-to-point joint reference (quintic time scaling)."""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class QuinticReference:
    """q_d(t) = q_start + (q_goal - q_start) s(t / duration), s(r) = 10 r^3 - 15 r^4 + 6 r^5.

    s has zero velocity and acceleration at both ends, so the reference starts and stops
    at rest; after ``duration`` it holds q_goal. Angles in rad, time in s.
    """

    q_start: tuple[float, ...]
    q_goal: tuple[float, ...]
    duration: float

    def __post_init__(self) -> None:
        if len(self.q_start) != len(self.q_goal):
            raise ValueError(
                f"q_start and q_goal must have equal length, got {len(self.q_start)} "
                f"and {len(self.q_goal)}"
            )
        if not self.duration > 0:
            raise ValueError(f"duration must be > 0 [s], got {self.duration!r}")

    def _s(self, t: float) -> float:
        r = min(max(t / self.duration, 0.0), 1.0)
        return r**3 * (10 - 15 * r + 6 * r**2)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_d, qd_d) at time t [s], each (n,)."""
        r = min(max(t / self.duration, 0.0), 1.0)
        s = self._s(t)
        ds = 30 * r**2 * (1 - r) ** 2 / self.duration
        q0, q1 = np.asarray(self.q_start), np.asarray(self.q_goal)
        return q0 + (q1 - q0) * s, (q1 - q0) * ds

    def path(self, t: np.ndarray) -> np.ndarray:
        """q_d at every time in t, shape (len(t), n): the numbers ``__call__`` gives (s in
        Python floats as there; NumPy's power differs from it in the last bit)."""
        s = np.array([self._s(float(ti)) for ti in t], dtype=float).reshape(-1, 1)
        q0, q1 = np.asarray(self.q_start), np.asarray(self.q_goal)
        return q0 + (q1 - q0) * s

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q_d, qd_d) at every time in t (N,), each (N, n): ``__call__`` vectorised.

        The reference is immutable, so a table of up to ``_MEMO_STEPS`` times is kept
        (the last ``_MEMO_SIZE``, read-only) and given again for the same times: a
        rollout's schedule asks for it once per call (about 20 us of small NumPy calls).
        """
        t = np.asarray(t, dtype=float)
        key = None
        if t.ndim == 1 and t.size <= _MEMO_STEPS:
            try:
                key = (self, t.tobytes())
                hit = _EVALUATED.get(key)
            except TypeError:  # fields given as lists or arrays: not hashable, no memo
                key = hit = None
            if hit is not None:
                return hit
        # clip as maximum/minimum (the same numbers at half the call cost); r**2 and
        # q_goal - q_start computed once
        r = np.minimum(np.maximum(t / self.duration, 0.0), 1.0)
        r = r[:, None]
        r2 = r**2
        s = r**3 * (10 - 15 * r + 6 * r2)
        ds = 30 * r2 * (1 - r) ** 2 / self.duration
        q0 = np.asarray(self.q_start)
        dq = np.asarray(self.q_goal) - q0
        q_d, qd_d = q0 + dq * s, dq * ds
        if key is not None:
            q_d.setflags(write=False)
            qd_d.setflags(write=False)
            with _MEMO_LOCK:
                if len(_EVALUATED) >= _MEMO_SIZE:
                    _EVALUATED.pop(next(iter(_EVALUATED)))
                _EVALUATED[key] = (q_d, qd_d)
        return q_d, qd_d


_MEMO_STEPS = 20_000  # longer tables are made anew (their cost is small beside the run)
_MEMO_SIZE = 8
_MEMO_LOCK = threading.Lock()
_EVALUATED: dict[tuple[QuinticReference, bytes], tuple[np.ndarray, np.ndarray]] = {}
