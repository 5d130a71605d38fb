"""The compiled rollout's step as an object: its chunks (C loop or VM) and its compilation.

:class:`CompiledStep` holds what :func:`hocbf.sim.compiled_step.compile_step` builds (the
halves around the QP, the layout of the step's outputs, the VM graph, built on first
use) and runs chunks: the C loop of :mod:`hocbf.sim.chunk_loop` in the library compiled
by :meth:`CompiledStep.compile`, or ``mapaccum`` in CasADi's virtual machine.
"""

from __future__ import annotations

import threading
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from hocbf.core.bounds import InputBounds
from hocbf.core.compiled import (
    DAQP_INCLUDE,
    CompileError,
    CompileMode,
    NativeCode,
    compile_native,
)
from hocbf.filters.step import FilterStep
from hocbf.sim.buffered_call import BufferedCall
from hocbf.sim.chunk_loop import LoopCall, loop_source, qp_loop_source
from hocbf.sim.outputs import Outputs
from hocbf.sim.step_graph import CompilableController, Verdict


class VMGraph:
    """The step's VM graph, built by ``build`` at the first use of ``function`` (a
    compiled rollout that passes its check never evaluates it again)."""

    def __init__(self, build: Callable[[], ca.Function]) -> None:
        self._build, self._function = build, None
        self._lock = threading.Lock()

    @property
    def function(self) -> ca.Function:
        with self._lock:
            if self._function is None:
                self._function = self._build()
            return self._function


@dataclass
class CompiledStep:
    """The step Function and what is needed to feed it and read its outputs.

    Attributes:
        graph: the step (x (n,), z (nz,), w (p,)) -> (x_next, z_next, out) for CasADi's
            virtual machine (``vm_function``, built at its first use: with a filter it
            holds DAQP as a ``conic`` node, which compiled chunks never call). Compiled
            chunks run as the C loop of :mod:`hocbf.sim.chunk_loop` over ``pre``, DAQP
            and ``post``.
        pre, post: the step's halves around the QP (None unfiltered), for the C loop:
            (x, z, w) -> the ``terms`` outputs, and (x, w, QP data, z_qp, lam_a, lam_x)
            -> (x_next, out). post_fallback: ``post`` at a certified-infeasible step, with
            s_lv in place of the multipliers (see
            :func:`~hocbf.sim.compiled_step.post_functions`).
        layout: names of the blocks of ``out``: u, u_nom, verdict (:class:`Verdict`),
            and with a filter use_qp, flags, residual, diag and post.
        step: the filter's :class:`FilterStep` (None unfiltered).
        n_filter_inputs: the schedule columns after the controller's (box, rates, t, p, s).
        jit: whether ``function`` is compiled C. compile_s: build time [s].
        check_at: the point (x, z, w) at which compiled code is checked against the VM.
        library: the compiled library (the step's halves and its chunk loop), None in
            the VM.
        sizes: (n, nz, p, size of out), the widths of a chunk's rows.
    """

    graph: VMGraph
    layout: Outputs
    step: FilterStep | None
    n_filter_inputs: int
    jit: bool
    compile_s: float
    controller: CompilableController
    bounds: InputBounds | None
    check_at: tuple[np.ndarray, ...] | None = None
    pre: ca.Function | None = None
    post: ca.Function | None = None
    post_fallback: ca.Function | None = None
    library: Path | None = None
    sizes: tuple[int, int, int, int] = (0, 0, 0, 0)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _chunks: dict[tuple, BufferedCall | LoopCall] = field(default_factory=dict)

    @property
    def vm_function(self) -> ca.Function:
        """The step in CasADi's virtual machine (built on first use, shared by copies)."""
        return self.graph.function

    def chunk(
        self, length: int, batch: int = 1, threads: int = 1, vm: bool = False
    ) -> BufferedCall | LoopCall:
        """``length`` steps of one run (compiled: the C loop of :mod:`hocbf.sim.chunk_loop`)
        or, in the VM, chained by mapaccum with ``batch`` runs mapped over ``threads``.

        Called with x0 (batch, n), z0 (batch, nz), W (batch * length, p), it returns
        X (batch * length, n), Z and OUT likewise: row b * length + j is step j of run b
        (the state after it, for X and Z). The C loop returns only the rows up to the
        first untrusted step. ``vm`` selects the virtual-machine step.

        The C loop is thread-safe (its state lives on the caller's stack and in DAQP
        workspaces of its own; the library's static memory belongs to ``hocbf_fn``'s
        conic node, which only the VM check calls), so concurrent callers share one
        library.
        """
        vm = vm or not self.jit
        if not vm and batch != 1:
            raise ValueError("the compiled chunk runs one run at a time (batch=1)")
        key = (length, batch, threads) if vm else ()
        call = self._chunks.get(key)
        if call is None:
            if vm:
                fn = self.vm_function.mapaccum("rollout_chunk", length, 2, {})
                if batch > 1:
                    fn = fn.map(batch, "thread", threads)
                call = self._chunks[key] = BufferedCall(fn, self._lock)
            else:
                assert self.library is not None
                call = self._chunks[key] = LoopCall(self.library, self.sizes)
        return call

    def compile(self, mode: CompileMode, check_at: Sequence[np.ndarray]) -> None:
        """Use compiled C from now on, checked against the VM at ``check_at`` (x, z, w)
        (``"auto"``: stays in the VM, with a warning, when that fails)."""
        self.check_at = tuple(np.asarray(v, dtype=float).reshape(-1) for v in check_at)
        native = self._native(mode)
        if native is None:
            return
        self.jit, self.library = True, native.load_path  # the checked inode, not the cache's
        try:
            self._check_loop()
        except CompileError as err:
            self.jit, self.library = False, None
            self._chunks.clear()
            if mode is CompileMode.JIT:
                raise
            warnings.warn(f"rollout: evaluating in CasADi's virtual machine ({err})",
                          RuntimeWarning, stacklevel=3)  # fmt: skip

    def _check_loop(self) -> None:
        """The C loop's first step at ``check_at`` agrees with the VM's step, or both
        report the QP unverified: the check of the whole compiled loop (DAQP included)
        against the VM's conic step."""
        x, z, w = self.check_at
        (X, Z, OUT), _ = self.chunk(1)(x, z, w.reshape(1, -1))
        want = [np.asarray(v, dtype=float).ravel() for v in self.vm_function(x, z, w)]
        column = self.layout.slices["verdict"].start
        # the VM (CasADi's conic) hands every infeasible QP to Python; the C loop may
        # compute the fallback itself (compared with the Python path by the tests)
        if want[2][column] == Verdict.UNVERIFIED_QP and OUT[0, column] in (
            Verdict.UNVERIFIED_QP,
            Verdict.FALLBACK,
        ):
            return
        for name, got, ref in (("state", X[0], want[0]), ("controller state", Z[0], want[1]),
                               ("outputs", OUT[0], want[2])):  # fmt: skip
            if not np.allclose(got, ref, rtol=1e-9, atol=1e-12, equal_nan=True):
                raise CompileError(f"the compiled chunk loop's {name} differs from the VM's")

    def _native(self, mode: CompileMode) -> NativeCode | None:
        """The chunk loop and the Functions it calls, compiled into one library.

        Unfiltered, the loop calls the step itself (checked against the VM here). With a
        filter it calls ``hocbf_pre``, the QP's outcome in C (:mod:`hocbf.runtime`, on
        the CasADi wheel's DAQP) and ``hocbf_post``: ``pre`` is the library's
        checked Function, and :meth:`_check_loop` checks the whole loop against the VM's
        step; the conic step is not compiled (nothing in C calls it)."""
        sizes, verdict = self.sizes, self.layout.slices["verdict"].start
        unverified = int(Verdict.UNVERIFIED_QP)
        if self.step is None or self.pre is None or self.post is None:
            driver = loop_source(*sizes, verdict, unverified)
            return compile_native(self.vm_function, mode, check_at=self.check_at, driver=driver)
        step = self.step
        q, n_diag = self.pre.nnz_out(0), self.pre.nnz_out(10)
        driver = qp_loop_source(sizes, verdict, unverified, q, step.hessian, step.k, n_diag,
                                int(Verdict.FALLBACK))  # fmt: skip
        # pre is also the library's checked Function (generated once more as hocbf_fn)
        extra = (self.pre, self.post, self.post_fallback)
        # the loop calls DAQP's API: the include makes the build link the wheel's DAQP
        driver = f"{DAQP_INCLUDE}\n{driver}"
        return compile_native(self.pre, mode, check_at=self.check_at, driver=driver, extra=extra)

    def schedule(
        self, t: np.ndarray, p: np.ndarray | None = None, s: np.ndarray | None = None
    ) -> np.ndarray:
        """(N, w) per-step inputs at times t (N,): controller schedule, then (with a
        filter) box, box rates, t, the filter's parameters and live settings.

        p: the parameters, (n_p,) for every step or (N, n_p) one row per step; s: the
        live settings (n_s,), the same at every step."""
        N = len(t)
        ctrl = np.asarray(self.controller.schedule(t), dtype=float).reshape(N, -1)
        if self.step is None:
            return ctrl.copy()
        n_p = self.step.n_params
        P = np.zeros((N, 0)) if p is None else np.asarray(p, dtype=float)
        if P.ndim == 1:
            P = np.broadcast_to(P, (N, P.size))
        if P.shape != (N, n_p):
            raise ValueError(f"params need shape ({n_p},) or ({N}, {n_p}), got {P.shape}")
        v = np.zeros(0) if s is None else np.asarray(s, dtype=float).reshape(-1)
        box = _box_rows(self.bounds, t)
        # one array written block by block (no stacked copies): [ctrl | box | t | p | s]
        c, b = ctrl.shape[1], ctrl.shape[1] + box.shape[-1]
        W = np.empty((N, b + 1 + n_p + v.size))
        W[:, :c], W[:, c:b], W[:, b] = ctrl, box, t
        if n_p:
            W[:, b + 1 : b + 1 + n_p] = P
        if v.size:
            W[:, b + 1 + n_p :] = v
        return W


def box_schedule(bounds: InputBounds, t: np.ndarray) -> np.ndarray:
    """(N, 4 q) of [lower, upper, lower rate, upper rate] at each t, as ``bounds`` gives them."""
    rows = _box_rows(bounds, t)
    return np.broadcast_to(rows, (len(t), rows.size)) if rows.ndim == 1 else rows


def _box_rows(bounds: InputBounds, t: np.ndarray) -> np.ndarray:
    """box_schedule's rows, or its one row (4 q,) when the bounds are constant."""
    if not bounds.is_time_varying:
        return np.concatenate([*bounds.at(0.0), *bounds.rate(0.0)])
    return np.array([np.concatenate([*bounds.at(ti), *bounds.rate(ti)]) for ti in t])
