"""Joint-space PID with an explicit integrator state, saturated to the input box."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np

from hocbf.core.bounds import InputBounds

Reference = Callable[[float], tuple[np.ndarray, np.ndarray]]


class PID:
    """u = sat_U(Kp e + Ki z + Kd e'),  e = q_d(t) - q,  e' = qd_d(t) - qd,  z' = e.

    The state is x = [q, qd] (2 n,). The integrator z is the controller's explicit state,
    owned by ``hocbf.simulate`` (a :class:`hocbf.StatefulController`). Anti-windup by
    conditional integration: z_j does not grow while joint j is saturated in the direction
    of its error. Saturation keeps u_nom inside U, as Theorem 3 assumes.

    Args:
        reference: t -> (q_d, qd_d), e.g. :class:`QuinticReference`.
        kp, ki, kd: per-joint gains (N m/rad, N m/(rad s), N m s/rad).
        bounds: the input box used for saturation.
    """

    def __init__(
        self,
        reference: Reference,
        kp: Sequence[float],
        ki: Sequence[float],
        kd: Sequence[float],
        bounds: InputBounds,
    ) -> None:
        self.reference = reference
        self.kp, self.ki, self.kd = (np.asarray(k, dtype=float) for k in (kp, ki, kd))
        n = self.kp.shape[0]
        for name, k in (("kp", self.kp), ("ki", self.ki), ("kd", self.kd)):
            if k.shape != (n,) or not np.all(np.isfinite(k)) or np.any(k < 0):
                raise ValueError(f"{name} must hold {n} finite gains >= 0, got {k}")
        if bounds.size != n:
            raise ValueError(f"bounds have {bounds.size} entries, the PID has {n} joints")
        self.n = n
        self.bounds = bounds

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.n)

    def _unsaturated(self, t: float, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q_d, qd_d = self.reference(t)
        e = q_d - x[: self.n]
        return self.kp * e + self.ki * z + self.kd * (qd_d - x[self.n :]), e

    def output(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        raw, _ = self._unsaturated(t, x, z)
        lo, hi = self.bounds.at(t)
        return np.clip(raw, lo, hi)

    def update(self, t: float, x: np.ndarray, z: np.ndarray, dt: float) -> np.ndarray:
        raw, e = self._unsaturated(t, x, z)
        lo, hi = self.bounds.at(t)
        winding = ((raw > hi) & (e > 0)) | ((raw < lo) & (e < 0))
        return z + np.where(winding, 0.0, e) * dt

    # -- compiled form (hocbf.rollout) ---------------------------------------------------
    def schedule(self, t: np.ndarray) -> np.ndarray:
        """Time-only inputs per step, (N, 4 n): [q_d, qd_d, lower, upper] at each t (N,).

        The same numbers :meth:`output` uses at those times (the reference's vectorised
        ``evaluate`` when it has one).
        """
        t = np.asarray(t, dtype=float)
        n = self.n
        out = np.empty((len(t), 4 * n))
        evaluate = getattr(self.reference, "evaluate", None)
        if evaluate is not None:
            out[:, :n], out[:, n : 2 * n] = evaluate(t)
        else:
            pairs = [self.reference(float(ti)) for ti in t]
            out[:, :n] = np.array([p[0] for p in pairs], dtype=float).reshape(len(t), n)
            out[:, n : 2 * n] = np.array([p[1] for p in pairs], dtype=float).reshape(len(t), n)
        if self.bounds.is_time_varying:
            lo, hi = (np.array(v) for v in zip(*(self.bounds.at(ti) for ti in t), strict=True))
        else:
            lo, hi = self.bounds.at(0.0)
        out[:, 2 * n : 3 * n], out[:, 3 * n :] = lo, hi
        return out

    def compiled_step(self, x: ca.SX, z: ca.SX, w: ca.SX, dt: float) -> tuple[ca.SX, ca.SX]:
        """(u_nom, z_next) as CasADi expressions of x (2 n,), z (n,) and a schedule row w.

        The same law as :meth:`output` and :meth:`update`, written with CasADi ops.
        """
        n = self.n
        q_d, qd_d, lo, hi = w[:n], w[n : 2 * n], w[2 * n : 3 * n], w[3 * n :]
        e = q_d - x[:n]
        raw = ca.DM(self.kp) * e + ca.DM(self.ki) * z + ca.DM(self.kd) * (qd_d - x[n:])
        winding = ca.logic_or(ca.logic_and(raw > hi, e > 0), ca.logic_and(raw < lo, e < 0))
        u = ca.fmin(ca.fmax(raw, lo), hi)
        return u, z + ca.if_else(winding, 0.0, e) * dt

    def cache_key(self) -> tuple:
        """A hashable value equal for PIDs that compile to the same rollout step.

        The step holds the gains and the joint count only: the reference and the input
        box enter through :meth:`schedule`, which ``hocbf.rollout`` always takes from the
        controller it is given. So two PIDs with equal gains share one compiled loop
        whatever their reference and bounds (which are still followed exactly).
        """
        gains = tuple(k.tobytes() for k in (self.kp, self.ki, self.kd))
        return ("PID", self.n, gains)

    def __repr__(self) -> str:
        return f"PID(kp={self.kp.tolist()}, ki={self.ki.tolist()}, kd={self.kd.tolist()})"
