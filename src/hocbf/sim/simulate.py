"""The closed loop: filter at each sample on the measured state, a plant advances the true state
(default: the system's own model, one RK4 step per period, zero-order hold on the input)."""

from __future__ import annotations

import datetime
import functools
import math
import numbers
import platform
import time
from collections.abc import Callable
from importlib import metadata as importlib_metadata
from typing import Any, Protocol

import numpy as np

from hocbf.core.symbolic import as_vector
from hocbf.core.system import ControlAffineSystem
from hocbf.errors import (
    ArgumentTypeError,
    MismatchError,
    SettingError,
    SimulationError,
)
from hocbf.filters.result import FilterResult, OnInfeasible
from hocbf.sim.info_table import InfoTable
from hocbf.sim.loop_step import (
    LoopStep,
    StatefulController,
    check_controller_output,  # noqa: F401 (re-exported)
    describe_system,
)
from hocbf.sim.observer_hook import Observer, as_estimate, check_observer, merged_params
from hocbf.sim.plant import ModelPlant, Plant, rk4_step_function  # noqa: F401 (re-exported)
from hocbf.sim.trajectory import Trajectory


class SafetyFilter(Protocol):
    def solve(self, t: float, x: np.ndarray, u_nom: np.ndarray) -> FilterResult: ...


#: Runtime parameters of a run: None, one value for the whole run (a mapping barrier
#: name -> 1-D array, or a plain array), or a callable t [s] -> such a value.
Params = Any


Controller = Callable[[float, np.ndarray], Any] | StatefulController


def simulate(
    system: ControlAffineSystem,
    controller: Controller,
    safety_filter: SafetyFilter | None = None,
    *,
    x0: Any,
    dt: float = 1e-3,
    duration: float = 10.0,
    on_infeasible: OnInfeasible | str = OnInfeasible.FALLBACK,
    progress: Callable[[int, int], None] | None = None,
    params: Params = None,
    plant: Plant | None = None,
    observer: Observer | None = None,
) -> Trajectory:
    """Run the closed loop x' = f(x) + g(x) u for ``duration`` seconds in steps of ``dt``.

    At each step k: y_k = plant.measure(); u_nom = controller(t_k, y_k);
    u = safety_filter.solve(t_k, y_k, u_nom).u (or u_nom without a filter); the plant
    holds u over [t_k, t_k + dt] and returns x_{k+1}. Without a plant, y_k = x_k and
    x_{k+1} = RK4(x_k, u, dt) on ``system`` (one step per period).

    Args:
        system: the plant.
        controller: ``(t, x) -> u_nom`` (q,), or a :class:`StatefulController`.
        safety_filter: any object with ``solve(t, x, u_nom) -> FilterResult``; None runs
            the nominal loop (status NOT_ACTIVE at every step).
        x0: initial state (n,).
        dt: step [s], > 0. duration: horizon [s]; N = round(duration / dt) steps.
        on_infeasible: ``"fallback"`` keeps going with the filter's fallback input;
            ``"raise"`` stops with :class:`InfeasibleQPError` at the first certified
            infeasible QP.
        progress: optional callback (step, n_steps), called every 1 % of the run.
        params: the filter's runtime parameters (see :meth:`hocbf.SafetyFilter.solve`):
            None, one value held over the whole run, or a callable ``t -> value`` called
            once per step at t_k (time only, so :func:`hocbf.rollout` can tabulate it; a
            perception estimate that changes every step goes here).
        plant: who advances the true state (:class:`hocbf.sim.plant.Plant`): None is the
            system's own model with one RK4 step per period; e.g.
            :class:`hocbf.mujoco.MujocoPlant` or :class:`hocbf.sim.plant.ModelPlant` (with
            substeps, noise, input delay). The filter and controller see ``measure()``;
            ``traj.x`` holds the true states. With a plant, ``info`` also holds
            ``"plant/x_measured"`` (N, n), ``"plant/u_applied"`` (N, q) and
            ``"plant/x_fine"`` (N, m, n), the true states at the end of each of the plant's
            m integration steps per period (:meth:`Trajectory.barrier_values` with
            ``between=True`` reads them).
        observer: an estimator (:mod:`hocbf.sim.observer_hook`) whose ``estimate(t, y)``
            fills ``params[observer.name]`` at every step (user ``params`` must then be
            None or a mapping without that name); recorded as
            ``info[f"observer/{observer.name}"]``.

    The returned trajectory's ``info`` holds the filter's per-step diagnostics (one
    preallocated column per key, see :mod:`hocbf.sim.info_table`) and ``"solve_s"``, the
    wall time of each ``safety_filter.solve`` call [s] (NaN unfiltered).

    Raises:
        MismatchError: the filter is built for another system object, or the controller's
            first output does not have the system's n_controls entries.
        SimulationError: the state or an input became NaN/inf (the step is named).
    """
    policy = OnInfeasible.parse(on_infeasible)
    n_steps = step_count(dt, duration)
    if not isinstance(system, ControlAffineSystem):
        raise ArgumentTypeError(
            f"system must be a hocbf.ControlAffineSystem, got {type(system).__name__}"
        )
    if not (callable(controller) or isinstance(controller, StatefulController)):
        raise ArgumentTypeError(
            f"controller must be a callable (t, x) -> u_nom or a StatefulController, "
            f"got {controller!r}"
        )
    if safety_filter is not None and not callable(getattr(safety_filter, "solve", None)):
        raise ArgumentTypeError(
            f"safety_filter must be None or have solve(t, x, u_nom), got {safety_filter!r}"
        )
    if progress is not None and not callable(progress):
        raise ArgumentTypeError(f"progress must be None or a callable, got {progress!r}")
    check_filter_system(system, safety_filter)
    if observer is None:
        params_at = params_schedule(params, safety_filter)
    else:  # checked per step once merged with the observer's block
        check_observer(observer, params)
        params_at = None if params is None else params if callable(params) else lambda t: params
    n, q = system.n_states, system.n_controls
    x = as_vector(x0, n, "x0").copy()
    if not np.isfinite(x).all():
        raise SimulationError(f"x0 is not finite: {x}")
    recording = plant is not None
    plant = ModelPlant(system) if plant is None else check_plant(system, plant)
    getattr(plant, "check_period", lambda dt: None)(dt)
    plant.reset(0.0, x)
    stateful = isinstance(controller, StatefulController)
    z = controller.initial_state() if stateful else None

    t_grid = np.arange(n_steps + 1) * dt
    xs = np.empty((n_steps + 1, n))
    us = np.empty((n_steps, q))
    u_noms = np.empty((n_steps, q))
    statuses = np.empty(n_steps, dtype=object)
    solve_s = np.full(n_steps, np.nan)  # wall time of each filter call [s]
    # diagnostics go straight into typed columns: a list of per-step dicts would cost
    # about a kilobyte a step and peak at 2.5x the final arrays
    infos = InfoTable(n_steps)
    extra = _PlantRecord(n_steps, n, q) if recording else None
    estimates: np.ndarray | None = None
    xs[0] = x
    y = plant.measure()  # what the filter sees
    if observer is not None:
        observer.reset(0.0, y.copy())
    every = max(1, n_steps // 100)
    wall = time.perf_counter()
    loop = LoopStep(system, controller, safety_filter, policy)

    def params_now(t: float, y: np.ndarray) -> Any:
        nonlocal estimates
        p = None if params_at is None else params_at(t)
        if observer is None:
            return p
        est = as_estimate(observer.estimate(t, y.copy()), observer.name, k,
                          None if estimates is None else estimates.shape[1])  # fmt: skip
        if estimates is None:
            estimates = np.empty((n_steps, est.shape[0]))
        estimates[k] = est
        return merged_params(p, observer.name, est)

    for k in range(n_steps):
        t = float(t_grid[k])
        if k:
            y = plant.measure()
        step = loop.decide(k, t, y, z, dt, params_now)
        z = step.z_next
        advanced = plant.advance(step.u, dt)
        x = advanced.x
        if observer is not None:
            observer.advance(t, y.copy(), advanced.applied.copy(), dt)
        if extra is not None:
            extra.put(k, y, advanced)
        loop.check_state(x, step.u, k, t, dt)
        xs[k + 1], us[k], u_noms[k], statuses[k] = x, step.u, step.u_nom, step.result.status
        solve_s[k] = step.solve_s
        infos.put(k, step.result.info)
        if progress is not None and (k % every == 0 or k == n_steps - 1):
            progress(k + 1, n_steps)
    wall = time.perf_counter() - wall

    meta = run_metadata(system, safety_filter, controller, x0=xs[0], dt=dt, duration=duration)
    meta["wall_s"] = wall
    info = infos.finish()
    info["solve_s"] = solve_s
    if extra is not None:
        info.update(extra.columns())
        meta["plant"] = repr(plant)
    if estimates is not None:
        info[f"observer/{observer.name}"] = estimates
    return Trajectory(t_grid, xs, us, u_noms, statuses, info, meta)


class _PlantRecord:
    """Per-step columns of a run with an explicit plant (measurements, inputs, fine states)."""

    def __init__(self, n_steps: int, n: int, q: int) -> None:
        self.measured = np.empty((n_steps, n))
        self.applied = np.empty((n_steps, q))
        self.fine: np.ndarray | None = None

    def put(self, k: int, y: np.ndarray, step: Any) -> None:
        if self.fine is None:
            self.fine = np.empty((self.measured.shape[0], *np.shape(step.fine)))
        self.measured[k], self.applied[k], self.fine[k] = y, step.applied, step.fine

    def columns(self) -> dict[str, np.ndarray]:
        return {
            "plant/x_measured": self.measured,
            "plant/u_applied": self.applied,
            "plant/x_fine": self.fine,
        }


def check_plant(system: ControlAffineSystem, plant: Any) -> Any:
    """``plant`` when it has the Plant methods and the system's sizes; else a clear error."""
    if not isinstance(plant, Plant):
        raise ArgumentTypeError(
            f"plant must be None or a hocbf.sim.plant.Plant (n_states, n_controls, reset, "
            f"measure, advance), got {type(plant).__name__}"
        )
    if (plant.n_states, plant.n_controls) != (system.n_states, system.n_controls):
        raise MismatchError(
            f"the plant {plant!r} has n_states={plant.n_states}, n_controls="
            f"{plant.n_controls}, but system {describe_system(system)}: map the plant's state "
            "and inputs to the system's (e.g. MujocoPlant(model, joints=robot.joint_names))"
        )
    return plant


def check_filter_system(system: ControlAffineSystem, safety_filter: Any) -> None:
    """MismatchError unless ``safety_filter.system`` (when it has one) is ``system``.

    Identity, not equal sizes: a unicycle filter on a double integrator has the same
    n_states and n_controls and would otherwise run silently.
    """
    own = getattr(safety_filter, "system", None)
    if safety_filter is None or own is None or own is system:
        return
    raise MismatchError(
        f"the safety filter {type(safety_filter).__name__} is built for system "
        f"{describe_system(own)}, but the loop runs system {describe_system(system)}: build "
        "the filter (and its barriers) with the system object you simulate"
    )


def params_schedule(params: Params, safety_filter: Any) -> Callable[[float], Any] | None:
    """``t -> params`` for the run, or None when no parameters are passed.

    A constant value is checked once here (through the filter's ``param_vector`` when it
    has one), so a wrong name or size fails before the first step.
    """
    if params is None:
        return None
    if safety_filter is None:
        raise ArgumentTypeError(f"params were given ({params!r}) but there is no safety filter")
    if callable(params):
        return params
    check = getattr(safety_filter, "param_vector", None)
    if check is not None:
        check(params)
    return lambda t: params


MAX_STEPS = 20_000_000
"""Most steps one simulate/rollout call makes (``round(duration / dt)``): the trajectory
is preallocated, and 2e7 steps of a 6-state system already hold ~1 GB of x alone."""


def step_count(dt: Any, duration: Any) -> int:
    """``round(duration / dt)`` after checking both [s]: real (ArgumentTypeError), dt
    finite > 0, duration finite >= dt, and at most :data:`MAX_STEPS` steps (SettingError
    stating the limit)."""
    dt = _real(dt, "dt")
    if not (math.isfinite(dt) and dt > 0):
        raise SettingError(f"dt must be a finite number > 0 [s], got {dt!r}")
    duration = _real(duration, "duration")
    if not (math.isfinite(duration) and duration >= dt):
        raise SettingError(f"duration must be finite and >= dt={dt} [s], got {duration!r}")
    steps = duration / dt
    if not steps <= MAX_STEPS:
        raise SettingError(
            f"duration / dt must be at most {MAX_STEPS:,} steps (the trajectory is "
            f"preallocated), got duration={duration!r} s / dt={dt!r} s = {steps:.4g} steps"
        )
    return int(round(steps))


def _real(value: Any, name: str) -> float:
    """``value`` as a float, or ArgumentTypeError naming the argument (str, None, bool)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ArgumentTypeError(
            f"{name} must be a real number [s], got {value!r} ({type(value).__name__})"
        )
    return float(value)


def stack_info(infos: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Per-step dicts -> dict of arrays; keys missing at some steps are filled with NaN,
    "" or False (None for enum columns), as :class:`~hocbf.sim.info_table.InfoTable` does."""
    table = InfoTable(len(infos))
    for k, info in enumerate(infos):
        table.put(k, info)
    return table.finish()


def package_versions() -> dict[str, str]:
    """Versions recorded in every Trajectory's metadata (a copy of a per-process cache)."""
    return dict(_package_versions())


@functools.cache
def _package_versions() -> dict[str, str]:
    # package metadata lookups cost 6-18 ms; installed versions do not change in a process
    versions = {"python": platform.python_version()}
    for name in ("hocbf", "casadi", "daqp", "numpy", "scipy"):
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def run_metadata(system: Any, safety_filter: Any, controller: Any, **params: Any) -> dict:
    try:
        name = system.name
    except AttributeError:  # (getattr with repr(system) as default would always build it)
        name = repr(system)
    return {
        "system": name,
        "filter": repr(safety_filter),
        "controller": repr(controller),
        **{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in params.items()},
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(),
        "versions": package_versions(),
    }
