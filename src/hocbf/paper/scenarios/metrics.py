"""Summary numbers of one run, as written to summary.json (API.md names)."""

from __future__ import annotations

from typing import Any

import numpy as np

from hocbf.sim.trajectory import Trajectory
from hocbf.studies.result import OPTIONAL_METRICS


def run_metrics(
    traj: Trajectory,
    b_between: np.ndarray,
    psi1: np.ndarray,
    q_ref: np.ndarray,
    infeasible: np.ndarray,
) -> dict[str, Any]:
    """Metrics of a run.

    Args:
        traj: the run.
        b_between: (K, n_obs) b_i at the samples and between them (Hermite points).
        psi1: (N + 1, n_obs) psi_1^i at the samples.
        q_ref: (N + 1, d) reference of the first d state components at the samples (the
            arm's 3 joint angles; a point mass's goal position).
        infeasible: (N,) certified-infeasible steps.
    """
    info = traj.info
    remark2 = info.get("remark2")
    fallback = info.get("fallback")
    solve_s = info.get("solve_s", np.array([np.nan]))
    finite_solve = solve_s[np.isfinite(solve_s)]
    err = traj.x[:, : q_ref.shape[1]] - q_ref
    return {
        "min_b": b_between.min(axis=0).tolist(),
        "min_psi1": psi1.min(axis=0).tolist(),
        "infeasible_qps": int(infeasible.sum()),
        "fallback_steps": int(np.sum(fallback == 1)) if fallback is not None else 0,
        # steps where Remark 2 fired for any barrier (a Type-2 run reports each barrier's)
        "remark2_steps": _steps_with(remark2),
        **{name: _optional(info.get(key), how) for name, (key, how) in OPTIONAL_METRICS.items()},
        "max_abs_u": float(np.abs(traj.u).max()),
        "rms_tracking_error": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
        "wall_s": float(traj.metadata.get("wall_s", np.nan)),
        "step_us_median": float(np.median(finite_solve) * 1e6) if finite_solve.size else None,
        "n_steps": traj.n_steps,
    }


def _steps_with(flags: np.ndarray | None) -> int:
    if flags is None:
        return 0
    flags = np.asarray(flags)
    return int(np.any(flags.reshape(len(flags), -1) == 1, axis=1).sum())


def _optional(values: np.ndarray | None, how: str) -> float | int | None:
    if values is None:
        return None
    if how == "count":
        return _steps_with(values)
    finite = values[np.isfinite(values)]
    if not finite.size:
        return None
    return float(finite.min() if how == "min" else finite.max())
