"""The measured result of one study rollout, for any system.

A :class:`StudyResult` holds the trajectory (state, input, nominal input, statuses and
the filter's per-step diagnostics), the barrier values at the samples, each barrier's
minimum over the run (between samples too) and optional system-specific extras. Its
:meth:`StudyResult.metrics` are what a database row stores in ``metrics``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hocbf.sim.trajectory import Trajectory, infeasible_steps

# fractions of a step at which b is checked between samples (PAPER-NOTES 11)
HERMITE_FRACTIONS = (0.25, 0.5, 0.75)
# Per-step diagnostics only some filters report: metric -> (info key, reduction). The
# metric is None for a run whose filter does not report the key (or only NaN).
OPTIONAL_METRICS: dict[str, tuple[str, str]] = {
    "k_F_min": ("k_F", "min"),
    "k_F_max": ("k_F", "max"),
    "relaxed_steps": ("relaxed", "count"),  # SlackHOCBFFilter: condition (9) violated
    "max_slack": ("slack", "max"),
    "omega_min": ("omega", "min"),  # OptimalDecayFilter
    "omega_max": ("omega", "max"),
}


@dataclass(frozen=True)
class StudyResult:
    """One rollout of one method, measured.

    Attributes:
        trajectory: the run (``x`` (N + 1, n), ``u`` and ``u_nom`` (N, q), ``status`` (N,)
            of :class:`hocbf.QPStatus`, ``info`` per-step diagnostics).
        barrier_values: (N + 1, n_b) b_i at every sample (units of b, e.g. m^2).
        min_b: (n_b,) minimum of each b_i over the run, between samples included; default:
            the minimum over the samples.
        extras: system-specific metrics (JSON-able numbers or lists), stored in the row's
            ``metrics`` beside the generic ones (e.g. the arm's ``rms_tracking_error``).
    """

    trajectory: Trajectory
    barrier_values: np.ndarray
    min_b: np.ndarray | None = None
    extras: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        values = np.asarray(self.barrier_values, dtype=float)
        if values.ndim == 1:
            values = values[:, None]
        if values.ndim != 2 or values.shape[0] != self.trajectory.x.shape[0]:
            raise ValueError(
                f"barrier_values must be (N + 1, n_barriers) = ({self.trajectory.x.shape[0]}, "
                f"n_b), got shape {np.shape(self.barrier_values)}"
            )
        object.__setattr__(self, "barrier_values", values)
        low = values.min(axis=0) if self.min_b is None else np.asarray(self.min_b, dtype=float)
        if low.shape != (values.shape[1],):
            raise ValueError(f"min_b must have one value per barrier, got {low.shape}")
        object.__setattr__(self, "min_b", low)
        clash = set(self.extras) & GENERIC_METRICS
        if clash:
            raise ValueError(f"extras may not redefine the generic metrics {sorted(clash)}")

    @property
    def state(self) -> np.ndarray:
        return self.trajectory.x

    @property
    def input(self) -> np.ndarray:
        return self.trajectory.u

    @property
    def statuses(self) -> np.ndarray:
        return self.trajectory.status

    def metrics(self) -> dict[str, Any]:
        """The generic metrics of the run, then the extras (see docs/studies.md)."""
        traj = self.trajectory
        info = traj.info
        remark2, fallback = info.get("remark2"), info.get("fallback")
        solve_s = info.get("solve_s", np.array([np.nan]))
        finite_solve = solve_s[np.isfinite(solve_s)]
        out: dict[str, Any] = {
            "min_b": [float(v) for v in self.min_b],
            "infeasible_qps": int(infeasible_steps(traj).sum()),
            "fallback_steps": int(np.sum(fallback == 1)) if fallback is not None else 0,
            # steps where Remark 2 fired for any barrier (a Type-2 run reports each one's)
            "remark2_steps": steps_with(remark2),
            **{name: _optional(info.get(k), how) for name, (k, how) in OPTIONAL_METRICS.items()},
            "max_abs_u": float(np.abs(traj.u).max()),
            "wall_s": float(traj.metadata.get("wall_s", np.nan)),
            "step_us_median": float(np.median(finite_solve) * 1e6) if finite_solve.size else None,
            "n_steps": traj.n_steps,
        }
        out.update(self.extras)
        return out


GENERIC_METRICS = frozenset(
    {"min_b", "infeasible_qps", "fallback_steps", "remark2_steps", "max_abs_u", "wall_s"}
    | {"step_us_median", "n_steps", *OPTIONAL_METRICS}
)


def steps_with(flags: np.ndarray | None) -> int:
    """Steps at which any of a step's flags (N,) or (N, k) is 1."""
    if flags is None:
        return 0
    flags = np.asarray(flags)
    return int(np.any(flags.reshape(len(flags), -1) == 1, axis=1).sum())


def _optional(values: np.ndarray | None, how: str) -> float | int | None:
    if values is None:
        return None
    if how == "count":
        return steps_with(values)
    finite = values[np.isfinite(values)]
    if not finite.size:
        return None
    return float(finite.min() if how == "min" else finite.max())
