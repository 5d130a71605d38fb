"""Run a scenario with a method and measure it."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.compiled import BufferedMap
from hocbf.paper.scenarios.arm import ArmScenario
from hocbf.paper.scenarios.metrics import measured_run
from hocbf.paper.scenarios.run_result import RunResult
from hocbf.sim.simulate import simulate
from hocbf.sim.trajectory import Trajectory
from hocbf.studies.result import HERMITE_FRACTIONS

# b is also checked between samples, on the cubic Hermite interpolant of q (PAPER-NOTES 11)
HERMITE_POINTS = HERMITE_FRACTIONS


def run(
    scenario: ArmScenario, method: str, progress: Callable[[int, int], None] | None = None
) -> RunResult:
    """Simulate ``scenario`` under ``method`` and compute its metrics."""
    flt = scenario.safety_filter(method)
    traj = simulate(
        scenario.arm.system,
        scenario.controller(),
        flt,
        x0=scenario.x0,
        dt=scenario.dt,
        duration=scenario.duration,
        progress=progress,
    )
    return measure(scenario, method, traj)


def measure(scenario: ArmScenario, method: str, traj: Trajectory) -> RunResult:
    """The metrics of ``traj``, a run of ``scenario`` under ``method`` (from any engine)."""
    q, qd = traj.x[:, :3], traj.x[:, 3:]
    ee = _end_effector(scenario, q)
    ee_between = _end_effector(scenario, hermite_between(q, qd, scenario.dt))
    q_ref, ee_ref = _reference_path(scenario.arm, scenario.reference(), traj.t.tobytes())
    return measured_run(scenario, method, traj, (ee, ee_between), (q_ref, ee_ref))


def _end_effector(scenario: ArmScenario, q: np.ndarray) -> np.ndarray:
    return _positions(scenario.arm, q)


def _positions(model: Any, q: np.ndarray) -> np.ndarray:
    return _end_effector_map(model, q.shape[0])(q)[0]


@functools.lru_cache(maxsize=8)
def _reference_path(model: Any, reference: Any, t: bytes) -> tuple[np.ndarray, np.ndarray]:
    """(q_ref, its end-effector path) at the times t (float64 bytes), read-only: every
    method and rollout of a study with one reference shares them."""
    q_ref = reference.path(np.frombuffer(t, dtype=float))
    ee_ref = _positions(model, q_ref)
    for arr in (q_ref, ee_ref):
        arr.setflags(write=False)
    return q_ref, ee_ref


@functools.lru_cache(maxsize=16)
def _end_effector_map(model: Any, n: int) -> BufferedMap:
    """(x_e, y_e) at n joint vectors (n, 3) -> (n, 2); kept, since a study measures
    thousands of runs of one arm (and building the map costs more than evaluating it)."""
    sym = ca.SX.sym("q", 3)
    return BufferedMap(ca.Function("ee", [sym], [model.end_effector(sym)]), n)


def hermite_between(q: np.ndarray, qd: np.ndarray, dt: float) -> np.ndarray:
    """q on the cubic Hermite interpolant at HERMITE_POINTS inside every step."""
    out = []
    for s in HERMITE_POINTS:
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        out.append(h00 * q[:-1] + h10 * dt * qd[:-1] + h01 * q[1:] + h11 * dt * qd[1:])
    return np.vstack(out)
