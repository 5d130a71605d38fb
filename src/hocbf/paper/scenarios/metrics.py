"""A scenario run measured: its RunResult and the summary numbers written to summary.json
(API.md names). The arm's and the point mass's measures differ only in their positions."""

from __future__ import annotations

from typing import Any

import numpy as np

from hocbf.paper.scenarios.run_result import RunResult
from hocbf.sim.trajectory import Trajectory
from hocbf.studies.result import OPTIONAL_METRICS, StudyResult

# the key order of summary.json
METRIC_KEYS = (
    "min_b", "min_psi1", "infeasible_qps", "fallback_steps", "remark2_steps",
    *OPTIONAL_METRICS, "max_abs_u", "rms_tracking_error", "wall_s", "step_us_median",
    "n_steps",
)  # fmt: skip


def disc_values(p: np.ndarray, obstacles) -> np.ndarray:
    """(K, n_obstacles) b_i = |p - c_i|^2 - r_i^2 at each row of p (K, 2) [m^2]."""
    return np.column_stack(
        [np.sum((p - np.asarray(o.center)) ** 2, axis=1) - o.radius**2 for o in obstacles]
    )


def measured_run(
    scenario: Any,
    method: str,
    traj: Trajectory,
    positions: tuple[np.ndarray, np.ndarray],
    reference: tuple[np.ndarray, np.ndarray],
) -> RunResult:
    """The RunResult of ``traj``, a run of ``scenario`` under ``method``.

    Args:
        positions: the point the discs act on, (N + 1, 2) at the samples and (3N, 2) at
            the Hermite points between them [m].
        reference: (N + 1, d) what the first d states track (the arm's joint reference,
            a point mass's goal) and its (N + 1, 2) path for plots.
    """
    b = disc_values(positions[0], scenario.obstacles)
    b_between = np.vstack([b, disc_values(positions[1], scenario.obstacles)])
    # a scenario whose barriers take runtime parameters says them in ``params``
    params = getattr(scenario, "params", None) or {}
    psi1 = np.column_stack(
        [
            bar.psi_samples(traj.x, params=params.get(bar.name))[:, 1]
            for bar in scenario.position_barriers
        ]
    )
    bounds = scenario.bounds()
    lower, upper = (np.array(v) for v in zip(*(bounds.at(t) for t in traj.t[:-1]), strict=True))
    return RunResult(
        scenario=scenario.name,
        method=method,
        trajectory=traj,
        obstacles=scenario.obstacles,
        b=b,
        psi1=psi1,
        ee=positions[0],
        ee_ref=reference[1],
        lower=lower,
        upper=upper,
        metrics=run_metrics(traj, b, b_between, psi1, reference[0]),
    )


def run_metrics(
    traj: Trajectory, b: np.ndarray, b_between: np.ndarray, psi1: np.ndarray, q_ref: np.ndarray
) -> dict[str, Any]:
    """The study's generic metrics of a run (:meth:`StudyResult.metrics`), with min b over
    ``b_between`` (K, n_obs: at the samples and the Hermite points), min psi_1 over
    ``psi1`` (N + 1, n_obs) and the RMS error of the first d states against ``q_ref``
    (N + 1, d), in summary.json's order."""
    err = traj.x[:, : q_ref.shape[1]] - q_ref
    extras = {
        "min_psi1": psi1.min(axis=0).tolist(),
        "rms_tracking_error": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
    }
    metrics = StudyResult(traj, b, b_between.min(axis=0), extras).metrics()
    return {key: metrics[key] for key in METRIC_KEYS}
