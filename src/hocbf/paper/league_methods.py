"""The league's methods beyond each family's own, and what every league row adds.

Per benchmark the competing filters need choices of their own, made here and stated in
docs/league.md: the braking bound a_max of :class:`hocbf.BrakingCBFFilter`, the backup
controller, set and horizon of :class:`hocbf.BackupCBFFilter`, and the PACBF's gains.
:func:`league_extras` adds to a row what the league reports beyond a study row: the
largest one-step input jump, per-step times and whether x0 lies in the method's own
certified set (read from the method's own diagnostics at step 0).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hocbf.filters.backup_filter import BackupCBFFilter
from hocbf.filters.braking_filter import BrakingCBFFilter
from hocbf.filters.pacbf_filter import PACBFFilter
from hocbf.sim.trajectory import Trajectory

# The league's names for the methods, in table order, and what each family calls them.
PAPER = ("proposed", "fixed_k_F", "proposed_exact_k_F", "proposed_best_ties")
LEAGUE_METHODS = (
    *PAPER,
    "slack",
    "optimal_decay",
    "braking",
    "pacbf",
    "backup",
    "no_feasibility_constraint",
    "unfiltered",
)
LABELS = {
    "proposed": "paper QP (55)/(20), k_F by QP (22)",
    "fixed_k_F": "paper, fixed k_F",
    "proposed_exact_k_F": "paper, exact k_F",
    "proposed_best_ties": "paper, best tied branch",
    "slack": "slack QP (13)",
    "optimal_decay": "optimal decay",
    "braking": "BrakingCBF (Breeden-Panagou)",
    "pacbf": "PACBF (Xiao et al.)",
    "backup": "BackupCBF (Gurriet et al.)",
    "no_feasibility_constraint": "plain QP (13)",
    "unfiltered": "no filter",
}
# What "in its own certified set" means for each method (docs/league.md).
CERTIFIED_SET = {
    "proposed": "b_i, psi_1, b_D >= 0 and b_F > 0 at x0 (Theorem 1)",
    "fixed_k_F": "as proposed",
    "proposed_exact_k_F": "as proposed",
    "proposed_best_ties": "as proposed",
    "slack": "none (psi >= 0 at x0 is reported: the HOCBF set, no feasibility claim)",
    "optimal_decay": "every psi_{m-1} > 0 at x0 (feasibility only)",
    "braking": "H(x0) >= 0",
    "pacbf": "none (psi >= 0 with p_1(0) is reported)",
    "backup": "the implicit set: h_implicit(x0) >= 0",
    "no_feasibility_constraint": "none (psi >= 0 at x0 is reported)",
    "unfiltered": "none",
}


def braking(system, h, bounds, a_max: float, gain: float, compile: str = "vm"):
    return BrakingCBFFilter(system, h, bounds, a_max=a_max, alpha=_linear(gain), compile=compile)


def pacbf(system, h, bounds, alphas, compile: str = "vm", **options: Any):
    """PACBF with p_1 in [0, 3] pulled back to 1 by a relaxed CLF (rate 1/s), p_2 free
    around 1: the public ACC code's structure at unit gains."""
    kw = dict(p0=1.0, p_min=0.0, p_max=3.0, p_rate=1.0, p_ref=1.0)
    kw.update(options)
    return PACBFFilter(system, h, bounds, alphas=alphas, compile=compile, **kw)


def backup(system, h, u_b, bounds, horizon, backup_set, n_samples, substeps=1, compile="vm"):
    """Backup CBF with the decay variable (the public QP, weight 2): feasible on S_I."""
    return BackupCBFFilter(
        system, h, u_b, bounds, horizon, backup_set=backup_set, n_samples=n_samples,
        substeps=substeps, decay_weight=2.0, compile=compile,
    )  # fmt: skip


def _linear(gain: float):
    from hocbf.core.class_k import Linear

    return Linear(gain)


def certified(method: str, metrics: dict) -> bool | None:
    """Whether x0 lies in ``method``'s own certified set (None: the method has none), from
    a row's metrics: ``start`` (the family's start margins: ``psi_x0`` the min of every b_i
    and psi_j^i at x0, ``b_F_x0`` and ``b_D_x0`` of the paper's method) and ``x0_diag``
    (the method's own diagnostics at step 0)."""
    start, diag = metrics.get("start") or {}, metrics.get("x0_diag") or {}
    if method in PAPER:
        return bool(start["psi_x0"] >= 0 and start["b_F_x0"] > 0 and start.get("b_D_x0", 0.0) >= 0)
    if method in ("braking", "backup"):
        return bool(diag["H" if method == "braking" else "h_implicit"] >= 0)
    if method == "optimal_decay":
        return bool(start["psi_x0"] > 0)
    if method in ("slack", "no_feasibility_constraint", "pacbf"):
        return bool(start["psi_x0"] >= 0)
    return None


def league_extras(traj: Trajectory) -> dict[str, Any]:
    """What a league row adds: ``u_jump_max`` (largest inf-norm of u_{k+1} - u_k),
    ``step_p50_us`` and ``step_p99_us`` of the per-step filter time
    (``info["solve_s"]``; under the compiled loop a chunk's wall time per step) and
    ``x0_diag`` (H and h_implicit at step 0, for the methods that report them)."""
    du = np.abs(np.diff(traj.u, axis=0)).max(axis=1) if traj.n_steps > 1 else np.zeros(1)
    solve = traj.info.get("solve_s")
    times = np.asarray(solve, dtype=float) * 1e6 if solve is not None else np.zeros(0)
    times = times[np.isfinite(times)]
    diag = {k: float(np.min(traj.info[k][0])) for k in ("H", "h_implicit") if k in traj.info}
    return {
        "u_jump_max": float(du.max()),
        "step_p50_us": float(np.median(times)) if times.size else None,
        "step_p99_us": float(np.percentile(times, 99)) if times.size else None,
        "x0_diag": diag,
    }
