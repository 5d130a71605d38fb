"""Compiled closed-loop rollouts: ``simulate``'s loop run in CasADi, chunk by chunk.

This module holds the entry points, their checks, the per-step schedule and the cache
of compiled loops; :mod:`hocbf.sim.rollout_run` runs one rollout (chunks, the steps
handed to Python), :mod:`hocbf.sim.chunk_record` reads a chunk's rows back.

The horizon runs in chunks through a ``mapaccum`` of one compiled step (controller +
filter QP + RK4, see :mod:`hocbf.sim.compiled_step`). Every step carries its verdict,
computed inside the step from the QP data (:mod:`hocbf.qp.measure`); the first step the
compiled path cannot vouch for -- an answer that fails the residual or KKT check (an
infeasible or failed QP), non-finite QP data or a non-finite value -- is redone exactly as
:func:`hocbf.simulate` does it
(controller, ``safety_filter.solve``, RK4), and the compiled loop restarts after it. So
certified INFEASIBLE statuses and the least-violation fallback come from the filter
itself, and the trajectory matches ``simulate``'s. The filter enters the loop through its
one step Function, so Remark 2, Type-2 overlaps and extra decision variables (slack,
optimal decay) run compiled.
"""

from __future__ import annotations

import dataclasses
import enum
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hocbf.core.compiled import CompileMode
from hocbf.core.symbolic import as_vector
from hocbf.core.system import ControlAffineSystem
from hocbf.errors import ArgumentTypeError, DimensionError, SimulationError
from hocbf.filters.base import SafetyFilter
from hocbf.filters.result import OnInfeasible
from hocbf.sim.chunk_record import COMPILED_REASON  # noqa: F401 (re-exported)
from hocbf.sim.compiled_step import CompiledStep, compile_step
from hocbf.sim.loop_step import check_controller_output
from hocbf.sim.rollout_run import Run, batch_loop, finish_group
from hocbf.sim.simulate import check_filter_system, params_schedule, step_count
from hocbf.sim.trajectory import Trajectory

_CACHE: dict[tuple, tuple[Any, CompiledStep]] = {}
_CACHE_SIZE = 8


def rollout(
    system: ControlAffineSystem,
    controller: Any,
    safety_filter: Any = None,
    *,
    x0: Any,
    dt: float = 1e-3,
    duration: float = 10.0,
    on_infeasible: OnInfeasible | str = OnInfeasible.FALLBACK,
    progress: Callable[[int, int], None] | None = None,
    compile: CompileMode | str = CompileMode.AUTO,
    params: Any = None,
) -> Trajectory:
    """:func:`hocbf.simulate` with the loop compiled; same arguments, same Trajectory.

    Args:
        system, controller, safety_filter, x0, dt, duration, on_infeasible, progress: as
            for :func:`hocbf.simulate`. The controller must implement
            :class:`hocbf.sim.compiled_step.CompilableController` (``hocbf.controllers.PID``
            does); the filter any :class:`hocbf.SafetyFilter` with solver "daqp".
        compile: ``"auto"`` (compiled C through :mod:`hocbf.core.compiled` when a
            compiler is found and the code checks out against the VM at the first step,
            else CasADi's virtual machine), ``"jit"`` (C or :class:`hocbf.CompileError`)
            or ``"vm"``.
        params: the filter's runtime parameters (see :meth:`hocbf.SafetyFilter.solve`):
            None, one value for the whole run, or a callable ``t -> value`` of time only,
            tabulated at the step times t_k into the per-step schedule (so the compiled
            loop sees the same numbers ``simulate`` passes at those steps). The filter's
            live settings are read at the start.

    Differences from ``simulate``: at compiled steps ``info["solver_reason"]`` says
    "compiled daqp ...", and ``info["solve_s"]`` is the chunk's wall time per step
    (controller, filter and RK4 together); ``metadata["rollout"]`` counts the steps done
    in Python and why, and records the JIT and build time.

    Compiled loops are cached (8 entries) by system, filter, dt, compile mode and the
    controller: by its ``cache_key()`` when it has one (``hocbf.controllers.PID`` and
    ``Compilable`` do: a new but identical controller reuses the loop), else by identity
    and attributes. The schedule (reference, bounds, params) always comes from the
    controller and params passed in.

    Raises:
        MismatchError: the filter is built for another system, or the controller's output
            does not have n_controls entries (as ``simulate``).
        NotCompilableError: the controller, filter or a Type-2 activation has no symbolic
            form (the message names it and the protocol to implement).
        CompileError: ``compile="jit"`` and no working C compiler.
        SimulationError, InfeasibleQPError: as ``simulate``.
    """
    policy, n_steps, x = _checked_run(system, x0, dt, duration, on_infeasible)
    t_grid = np.arange(n_steps + 1) * dt
    compiled = _compiled(
        system, controller, safety_filter, dt, CompileMode.parse(compile), x, params
    )
    p, schedule = _schedule(compiled, safety_filter, params, t_grid)
    run = Run(system, controller, safety_filter, compiled, policy, x, t_grid, schedule, p)
    wall = time.perf_counter()
    run.finish(progress)
    return run.trajectory(time.perf_counter() - wall, x0=x, dt=dt, duration=duration)


def rollout_batch(
    system: ControlAffineSystem,
    controller: Any,
    safety_filter: Any,
    x0s: Any,
    *,
    dt: float = 1e-3,
    duration: float = 10.0,
    on_infeasible: OnInfeasible | str = OnInfeasible.FALLBACK,
    compile: CompileMode | str = CompileMode.AUTO,
    threads: int = 2,
    params: Any = None,
) -> list[Trajectory]:
    """:func:`rollout` from each row of ``x0s`` (B, n), the B runs in one CasADi call.

    Compiled, the runs are split into ``threads`` groups, each group run by run in its
    own Python thread, all on the one compiled library (its chunk loop is thread-safe and
    runs without the GIL, see docs/rollout.md). In
    the VM the runs advance together through a CasADi thread map of the chunk Function
    over ``threads`` threads; a run whose chunk holds a step that needs the Python path
    leaves the batch there and is finished on its own, as :func:`rollout` would continue
    it. Returns one Trajectory
    per row, equal to ``rollout`` from that row; ``metadata["wall_s"]`` is the batch's
    wall time divided by B.
    """
    x0s = np.asarray(x0s, dtype=float)
    if x0s.ndim != 2 or x0s.shape[1] != system.n_states or x0s.shape[0] < 1:
        raise DimensionError(
            f"x0s must have shape (B, {system.n_states}) with B >= 1, got {np.shape(x0s)}"
        )
    if int(threads) != threads or threads < 1:
        raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
    checked = [_checked_run(system, x0, dt, duration, on_infeasible) for x0 in x0s]
    policy, n_steps = checked[0][0], checked[0][1]
    t_grid = np.arange(n_steps + 1) * dt
    mode = CompileMode.parse(compile)
    compiled = _compiled(system, controller, safety_filter, dt, mode, checked[0][2], params)
    p, schedule = _schedule(compiled, safety_filter, params, t_grid)
    runs = [
        Run(system, controller, safety_filter, compiled, policy, x, t_grid, schedule, p)
        for _, _, x in checked
    ]
    wall = time.perf_counter()
    if compiled.jit:
        # compiled: each run is its own C loop; one Python thread per group of runs (the
        # loop is thread-safe and ctypes releases the GIL while it runs); steps done in
        # Python take turns (_PYTHON_STEPS)
        n_groups = min(int(threads), len(runs))
        groups = [runs[g::n_groups] for g in range(n_groups)]
        workers = [threading.Thread(target=finish_group, args=(group,)) for group in groups]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
        for r in runs:
            if r.error is not None:
                raise r.error
    else:
        batch_loop(runs, n_steps, int(threads))
        for r in runs:
            r.finish(None)
    wall = time.perf_counter() - wall
    return [
        r.trajectory(wall / len(runs), x0=x0, dt=dt, duration=duration)
        for r, x0 in zip(runs, x0s, strict=True)
    ]


def _check_controller(system: ControlAffineSystem, controller: Any, x0: np.ndarray) -> None:
    """simulate's check of the controller's output size at its first call (t = 0, x0)."""
    initial = getattr(controller, "initial_state", None)
    output = getattr(controller, "output", None)
    if initial is not None and output is not None:
        raw = output(0.0, x0, np.asarray(initial(), dtype=float))
    elif callable(controller):
        raw = controller(0.0, x0)
    else:
        return  # compile_step names what is missing
    check_controller_output(raw, system, controller)


def _schedule(
    compiled: CompiledStep, safety_filter: Any, params: Any, t_grid: np.ndarray
) -> tuple[np.ndarray | None, np.ndarray]:
    """The per-step parameter vectors (N, n_p) (None without parameters) and the
    per-step schedule of the whole horizon (N, w); N = len(t_grid) - 1."""
    t = t_grid[:-1]
    if safety_filter is None:
        params_schedule(params, None)  # names the stray params, if any
        return None, compiled.schedule(t)
    at = params_schedule(params, safety_filter)
    if at is None or not callable(params):
        p = safety_filter.param_vector(params)
        P = None if p is None else np.broadcast_to(p, (len(t), p.size))
    else:  # time-only: tabulated at the step times, the values simulate passes there
        rows = [safety_filter.param_vector(at(float(tk))) for tk in t]
        P = None if rows[0] is None else np.array(rows)
    return P, compiled.schedule(t, P, safety_filter._settings.copy())


def _checked_run(
    system: ControlAffineSystem, x0: Any, dt: float, duration: float, on_infeasible: Any
) -> tuple[OnInfeasible, int, np.ndarray]:
    policy = OnInfeasible.parse(on_infeasible)
    n_steps = step_count(dt, duration)
    if not isinstance(system, ControlAffineSystem):
        raise ArgumentTypeError(
            f"system must be a hocbf.ControlAffineSystem, got {type(system).__name__}"
        )
    x = as_vector(x0, system.n_states, "x0").copy()
    if not np.isfinite(x).all():
        raise SimulationError(f"x0 is not finite: {x}")
    return policy, n_steps, x


def _compiled(
    system: Any,
    controller: Any,
    safety_filter: Any,
    dt: float,
    mode: CompileMode,
    x0: np.ndarray,
    params: Any,
) -> CompiledStep:
    """Build (or reuse) the step Function; the cache holds the objects, so ids stay theirs.

    The key also holds the objects' plain attributes, so a filter whose k_F0 (or a PID
    whose gains) changed since the last call is compiled afresh. Compiled code is checked
    against the VM at this run's first step (x0 and the inputs at t = 0). simulate's
    checks come first: the filter's system, and the controller's output size at (0, x0),
    which a cached loop skips only for the very controller it was built (and checked) for.
    """
    check_filter_system(system, safety_filter)
    key = _cache_key(system, controller, safety_filter, dt, mode)
    hit = _CACHE.get(key)
    if hit is not None:
        # the graph is shared; the schedule (reference, bounds) is this controller's and
        # the box this filter's
        if hit[0][1] is not controller:  # the entry's own controller was checked at its build
            _check_controller(system, controller, x0)
        compiled = hit[1]
        bounds = None if safety_filter is None else safety_filter.bounds
        if compiled.controller is not controller or compiled.bounds is not bounds:
            compiled = dataclasses.replace(compiled, controller=controller, bounds=bounds)
        return compiled
    _check_controller(system, controller, x0)
    compiled = compile_step(system, controller, safety_filter, dt, CompileMode.VM)
    if mode is not CompileMode.VM:
        started = time.perf_counter()
        _, first = _schedule(compiled, safety_filter, params, np.array([0.0, dt]))
        z0 = np.asarray(controller.initial_state(), dtype=float)
        compiled.compile(mode, (x0, z0, first[0]))
        compiled.compile_s += time.perf_counter() - started
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    part = safety_filter.step if isinstance(safety_filter, SafetyFilter) else safety_filter
    _CACHE[key] = ((system, controller, part), compiled)
    return compiled


def _cache_key(
    system: Any, controller: Any, safety_filter: Any, dt: float, mode: CompileMode
) -> tuple:
    """The key of the compiled loop of these objects (see :func:`_compiled`)."""
    # a filter enters the loop through its step alone (the box is a schedule input), so
    # filters sharing one step (SafetyFilter.with_bounds) share the loop
    part = safety_filter.step if isinstance(safety_filter, SafetyFilter) else safety_filter
    cache_key = getattr(controller, "cache_key", None)
    if callable(cache_key):  # identical controllers share a loop, whatever their id
        return (id(system), id(part), ("key", cache_key()), float(dt), mode)
    objects = (system, controller, safety_filter)
    return (id(system), id(controller), id(part), *map(_fingerprint, objects), float(dt), mode)


def _fingerprint(obj: Any) -> tuple:
    """Hashable snapshot of an object's numeric and string attributes (a controller's gains).

    A filter's settings are fixed at construction or live inputs of the step, so its
    identity is its key."""
    if obj is None or isinstance(obj, SafetyFilter):
        return ()
    items: list[tuple[str, Any]] = []
    for name, value in sorted(vars(obj).items()) if hasattr(obj, "__dict__") else ():
        if isinstance(value, np.ndarray):
            items.append((name, value.tobytes()))
        elif isinstance(value, (bool, int, float, str, enum.Enum)):
            items.append((name, value))
    return tuple(items)


__all__: Sequence[str] = ("rollout", "rollout_batch")
