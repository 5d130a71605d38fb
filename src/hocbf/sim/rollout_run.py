"""One compiled rollout in progress: its buffers, its chunks and the steps handed to Python.

:class:`Run` advances a rollout chunk by chunk (:meth:`CompiledStep.chunk`), keeps the
steps up to the first one the compiled step cannot vouch for (its verdict, read by
:mod:`hocbf.sim.chunk_record`) and redoes that one in Python with
:class:`hocbf.sim.loop_step.LoopStep`, the step ``simulate`` runs, then RK4 in the VM.
:func:`batch_loop` advances several runs together in the VM; :func:`finish_group` runs a
compiled group in a worker thread.
"""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hocbf.core.compiled import CompiledFunction
from hocbf.core.system import ControlAffineSystem
from hocbf.filters.result import OnInfeasible
from hocbf.sim.chunk_record import record_rows
from hocbf.sim.compiled_step import REASONS, CompiledStep, Verdict
from hocbf.sim.info_table import InfoTable
from hocbf.sim.loop_step import LoopStep
from hocbf.sim.plant import rk4_step_function
from hocbf.sim.simulate import run_metadata
from hocbf.sim.step_graph import FALLBACK_CODE, TRUSTED_CODE
from hocbf.sim.trajectory import Trajectory

# Chunk lengths: after a step done in Python the next chunk is short (the next step is
# often also hard), then each clean chunk is 8 times longer, up to the maximum. When a
# chunk fails at its very first step (e.g. Remark 2 active for a long stretch), the next
# 1, 2, 4, ... steps go straight to Python, up to MAX_PYTHON_RUN while that repeats. A
# compiled (C) run starts with MAX_CHUNK: its loop stops at the first untrusted step.
FIRST_CHUNK = 8
GROWTH = 8
MAX_CHUNK = 4096
MAX_PYTHON_RUN = 64

# Steps done in Python take turns across threads (rollout_batch's groups, or rollouts
# called from several threads): a filter's numeric driver serves one caller at a time.
_PYTHON_STEPS = threading.Lock()
_CACHE_SIZE = 8


def finish_group(runs: list[Run]) -> None:
    """Finish ``runs`` one after the other (a worker thread); an error is kept on its run
    and raised by the caller, in run order."""
    for r in runs:
        try:
            r.finish(None)
        except Exception as err:  # noqa: BLE001 -- re-raised in the calling thread
            r.error = err
            return


def batch_loop(runs: list[Run], n_steps: int, threads: int) -> None:
    """Advance ``runs`` together by VM chunks while every chunk is clean for all of them.

    A run whose chunk holds an untrusted step keeps the steps before it and leaves the
    batch; if the call fails, every run leaves. ``Run.finish`` continues them afterwards.
    """
    in_batch = list(range(len(runs)))
    length = min(MAX_CHUNK, n_steps)
    compiled = runs[0].compiled
    while in_batch and runs[in_batch[0]].k < n_steps:
        k = runs[in_batch[0]].k
        size = min(length, n_steps - k)
        W = runs[0].schedule[k : k + size]
        # runs that left the batch get a batch member's state (theirs is at another step)
        stand_in = runs[in_batch[0]]
        members = [r if b in in_batch else stand_in for b, r in enumerate(runs)]
        inputs = (
            np.array([r.x for r in members]),
            np.array([r.z for r in members]),
            np.tile(W, (len(runs), 1)),
        )
        started = time.perf_counter()
        (X, Z, OUT), ok = compiled.chunk(size, len(runs), threads)(*inputs)
        if not ok:  # a failed call writes nothing: each run goes on alone (VM rerun there)
            return
        seconds = (time.perf_counter() - started) / len(in_batch)
        kept = []
        for b in in_batch:
            rows = slice(b * size, (b + 1) * size)
            if runs[b].take_chunk(X[rows], Z[rows], OUT[rows], W, seconds, python_now=False):
                kept.append(b)
        in_batch = kept


class Run:
    """The mutable state of one rollout: buffers filled step by step in time order."""

    def __init__(
        self,
        system: ControlAffineSystem,
        controller: Any,
        safety_filter: Any,
        compiled: CompiledStep,
        policy: OnInfeasible,
        x0: np.ndarray,
        t_grid: np.ndarray,
        schedule: np.ndarray,
        params: np.ndarray | None = None,
    ) -> None:
        self.system, self.controller, self.filter = system, controller, safety_filter
        self.params = params  # (N, n_p) per-step parameter vectors, or None
        self.compiled, self.policy = compiled, policy
        self.t, self.schedule = t_grid, schedule
        self.dt = float(t_grid[1])  # t_grid = arange(N + 1) * dt, so t_grid[1] is dt itself
        N, n, q = len(t_grid) - 1, system.n_states, system.n_controls
        self.N, self.q = N, q
        self.k = 0
        self.x = x0.copy()
        self.z = np.asarray(controller.initial_state(), dtype=float).reshape(-1).copy()
        self.xs = np.empty((N + 1, n))
        self.xs[0] = x0
        self.us, self.u_noms = np.empty((N, q)), np.empty((N, q))
        self.status = np.empty(N, dtype=object)
        self.solve_s = np.full(N, np.nan)
        self.info = InfoTable(N)
        # why steps ran in Python: the check that failed, or "after_python" for the steps
        # sent there directly after a chunk that failed at once (see MAX_PYTHON_RUN)
        self.python_reasons = {
            "unverified_qp": 0,
            "non_finite_qp": 0,
            "non_finite": 0,
            "after_python": 0,
        }
        # the fallback steps the C loop computed; under on_infeasible="raise" (the
        # rollout's or the filter's) such a step goes to Python, which raises
        self.keep_fallback = policy is OnInfeasible.FALLBACK and (
            safety_filter is None or safety_filter.on_infeasible is OnInfeasible.FALLBACK
        )
        self.compiled_fallbacks = 0
        self.error: Exception | None = None
        self.pending: str | None = None  # reason of a step left for the Python path

    # -- compiled chunks -------------------------------------------------------------
    def _evaluate(self, length: int, inputs: tuple) -> list[np.ndarray]:
        """One chunk of this run: X, Z, OUT (compiled: up to the first untrusted step,
        where a step whose C code aborted on a DAQP failure is reported unverified)."""
        out, _ = self.compiled.chunk(length)(*inputs)
        return out

    def finish(self, progress: Callable[[int, int], None] | None) -> None:
        """Run to the end of the horizon: compiled chunks, Python where they stop."""
        # the C loop stops at the first untrusted step itself, so a clean start takes the
        # whole horizon in one chunk (up to MAX_CHUNK): each chunk costs ~0.15 ms in Python
        length = MAX_CHUNK if getattr(self.compiled, "jit", False) else FIRST_CHUNK
        python_run = 0
        if self.pending is not None:  # left a batch at a step that needs Python
            self.python_reasons[self.pending] += 1
            self.pending = None
            self._python_step()
        while self.k < self.N:
            size = min(length, self.N - self.k)  # the last chunk ends at the horizon
            W = self.schedule[self.k : self.k + size]
            started = time.perf_counter()
            X, Z, OUT = self._evaluate(size, (self.x, self.z, W))
            seconds = time.perf_counter() - started
            k = self.k
            if self.take_chunk(X, Z, OUT, W, seconds):
                length, python_run = min(length * GROWTH, MAX_CHUNK), 0
            else:
                length = FIRST_CHUNK
                python_run = min(max(1, 2 * python_run), MAX_PYTHON_RUN) if self.k == k + 1 else 0
                for _ in range(min(python_run, self.N - self.k)):
                    self.python_reasons["after_python"] += 1
                    self._python_step()
            if progress is not None:
                progress(self.k, self.N)

    def take_chunk(
        self,
        X: np.ndarray,
        Z: np.ndarray,
        OUT: np.ndarray,
        W: np.ndarray,
        seconds: float,
        python_now: bool = True,
    ) -> bool:
        """Keep the chunk's steps up to the first untrusted one, do that one in Python.

        X (length, n), Z (length, nz), OUT (length, size): row j is step j of the chunk.
        Returns True when every step of the chunk was kept. With ``python_now`` False
        (batch threads) the untrusted step is left pending for :meth:`finish`.
        """
        L = X.shape[0]
        layout = self.compiled.layout
        code = layout.take("verdict", OUT)[:, 0]
        j = L
        if code.any():  # not every step plainly trusted (code 0): find the first to redo
            untrusted = code != TRUSTED_CODE
            if self.keep_fallback:  # the C loop's certified-infeasible fallback, as Python's
                untrusted &= code != FALLBACK_CODE
            if untrusted.any():
                j = int(untrusted.argmax())
        if j:
            k = self.k
            self.xs[k + 1 : k + 1 + j] = X[:j]
            self.us[k : k + j] = layout.take("u", OUT[:j])
            self.u_noms[k : k + j] = layout.take("u_nom", OUT[:j])
            self.compiled_fallbacks += record_rows(
                self.compiled, self.info, self.status, k, OUT[:j], code[:j]
            )
            self.solve_s[k : k + j] = seconds / L
            self.k += j
            if self.k < self.N:  # the run goes on from there (at the end, xs[N] holds it)
                self.x, self.z = X[j - 1].copy(), Z[j - 1].copy()
        if j == L:
            return True
        reason = REASONS[Verdict(int(code[j]))]
        if python_now:
            self.python_reasons[reason] += 1
            self._python_step()
        else:
            self.pending = reason
        return False

    def _params_mapping(self, t: float, x: np.ndarray) -> Any:
        """The parameters of step k as ``solve`` takes them (the run has parameters)."""
        p = self.params[self.k]
        return {b.name: p[b.start : b.start + b.size] for b in self.filter.step.params}

    # -- one step exactly as simulate ----------------------------------------------------
    @functools.cached_property
    def loop(self) -> LoopStep:
        """simulate's Python step, made at the first step handed to Python."""
        return LoopStep(self.system, self.controller, self.filter, self.policy)

    def _python_step(self) -> None:
        with _PYTHON_STEPS:
            self._python_step_unlocked()

    def _python_step_unlocked(self) -> None:
        k, x = self.k, self.x
        t = float(self.t[k])
        params = None if self.params is None else self._params_mapping
        step = self.loop.decide(k, t, x, self.z, self.dt, params)
        if self.loop.stateful:
            self.z = np.asarray(step.z_next, dtype=float).reshape(-1)
        x_next = _rk4_step(self.system, x, step.u, self.dt)
        self.loop.check_state(x_next, step.u, k, t, self.dt)
        self.xs[k + 1], self.us[k], self.u_noms[k] = x_next, step.u, step.u_nom
        self.status[k], self.solve_s[k] = step.result.status, step.solve_s
        self.info.put(k, step.result.info)
        self.x, self.k = x_next, k + 1

    def trajectory(self, wall: float, **params: Any) -> Trajectory:
        meta = run_metadata(self.system, self.filter, self.controller, **params)
        meta["wall_s"] = wall
        meta["rollout"] = {
            "jit": self.compiled.jit,
            "build_s": self.compiled.compile_s,
            "python_steps": int(sum(self.python_reasons.values())),
            "python_reasons": dict(self.python_reasons),
            "compiled_fallbacks": self.compiled_fallbacks,
        }
        info = self.info.finish()
        info["solve_s"] = self.solve_s
        return Trajectory(self.t, self.xs, self.us, self.u_noms, self.status, info, meta)


_RK4: dict[int, tuple[ControlAffineSystem, CompiledFunction, threading.Lock]] = {}


def _rk4_step(system: ControlAffineSystem, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """x after one RK4 step: simulate's RK4 Function in the VM (the same numbers), on
    buffers kept per system (a plain call converts every argument: 50 us on the arm);
    the lock keeps rollouts in several threads off each other's buffers."""
    hit = _RK4.get(id(system))
    if hit is None or hit[0] is not system:
        if len(_RK4) >= _CACHE_SIZE:
            _RK4.pop(next(iter(_RK4)), None)
        fn = CompiledFunction(rk4_step_function(system), "vm")
        hit = _RK4[id(system)] = (system, fn, threading.Lock())
    _, fn, lock = hit
    with lock:
        fn.inputs[0][:], fn.inputs[1][:], fn.inputs[2][0] = x, u, dt
        fn.evaluate()
        return fn.outputs[0].copy()
