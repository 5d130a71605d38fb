"""One closed-loop step (nominal controller + safety filter + RK4) as a CasADi Function.

The step maps (x_k, z_k, w_k) to (x_{k+1}, z_{k+1}, out_k): z is the controller's state,
w_k the step's time-only inputs (the controller's schedule and the input box with its
rates, evaluated numerically per step exactly as the Python path evaluates them), and
out_k the data the rollout needs to verify the step afterwards (the QP rows, the solver's
point and multipliers) plus the filter's diagnostics. The QP is solved by DAQP through
CasADi's ``conic`` plugin. ``mapaccum`` chains the step over a chunk of the horizon.

With a C compiler the step is JIT-compiled (CasADi's shell compiler, gcc -O2, DAQP linked
from the CasADi wheel); otherwise CasADi's virtual machine evaluates it.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from hocbf.core.bounds import InputBounds
from hocbf.core.compiled import CompileMode
from hocbf.core.system import ControlAffineSystem
from hocbf.errors import NotCompilableError
from hocbf.filters.base import SafetyFilter
from hocbf.filters.step import FilterStep
from hocbf.sim.outputs import Outputs
from hocbf.sim.simulate import rk4_step_function


@runtime_checkable
class CompilableController(Protocol):
    """A nominal controller that can run inside the compiled rollout.

    Time-only parts (a reference, time-varying bounds) are tabulated numerically by
    ``schedule`` at the step times, giving the same numbers the numeric path uses; the
    state-dependent law is written with CasADi ops by ``compiled_step``. The numeric
    methods (:class:`hocbf.StatefulController`'s ``output``/``update``) stay in use for
    steps the rollout hands to Python.
    """

    def initial_state(self) -> np.ndarray: ...

    def schedule(self, t: np.ndarray) -> np.ndarray:
        """(N, p) time-only inputs at the step times t (N,)."""
        ...

    def compiled_step(self, x: ca.SX, z: ca.SX, w: ca.SX, dt: float) -> tuple[ca.SX, ca.SX]:
        """(u_nom (q,), z_next) in symbols x (n,), z, and one schedule row w (p,)."""
        ...


def jit_options() -> dict[str, Any] | None:
    """CasADi JIT options (gcc -O2, DAQP from the CasADi wheel), or None if unavailable.

    Sources and libraries go to one temporary directory per process, removed at exit
    (CasADi would write them to the working directory and keep them while loaded).
    """
    compiler = shutil.which("gcc") or shutil.which("cc")
    root = Path(ca.__file__).parent
    if compiler is None or not (root / "include" / "daqp" / "api.h").exists():
        return None
    directory = _jit_directory()
    return {
        "jit": True,
        "compiler": "shell",
        "jit_cleanup": False,  # the directory is removed at exit instead
        "jit_name": "hocbf_step",
        "jit_options": {
            "compiler": compiler,
            "compiler_flags": ["-O2", f"-I{root / 'include'}"],
            "linker_flags": [f"-L{root}", "-ldaqp", f"-Wl,-rpath,{root}"],
            "directory": f"{directory}{os.sep}",
            "cleanup": False,
            "verbose": False,
        },
    }


_JIT_DIRECTORY: list[Path] = []


def _jit_directory() -> Path:
    if not _JIT_DIRECTORY:
        path = Path(tempfile.mkdtemp(prefix="hocbf-jit-"))
        atexit.register(shutil.rmtree, path, ignore_errors=True)
        _JIT_DIRECTORY.append(path)
    return _JIT_DIRECTORY[0]


@dataclass
class CompiledStep:
    """The step Function and what is needed to feed it and read its outputs.

    Attributes:
        function: (x (n,), z (nz,), w (p,)) -> (x_next, z_next, out); JIT-compiled when
            ``jit``. vm_function: the same graph in CasADi's virtual machine. Generated C
            code aborts the whole call where DAQP reports failure (``error_on_fail`` is not
            honoured there), so a chunk whose JIT call fails is rerun in the VM.
        layout: names of the blocks of ``out`` (u, u_nom, and with a filter the step
            Function's outputs, the solver's z, lam_a, lam_x and the post diagnostics).
        step: the filter's :class:`FilterStep` (None unfiltered).
        n_filter_inputs: the schedule columns after the controller's (box, rates, t, p, s).
        jit: whether ``function`` is compiled C. compile_s: build time [s].
    """

    function: ca.Function
    vm_function: ca.Function
    layout: Outputs
    step: FilterStep | None
    n_filter_inputs: int
    jit: bool
    compile_s: float
    controller: CompilableController
    bounds: InputBounds | None
    jit_opts: dict[str, Any] | None = None
    _copies: list[ca.Function] = field(default_factory=list)
    _locks: dict[int, threading.Lock] = field(default_factory=dict)
    _chunks: dict[tuple[int, int, int, bool, int], BufferedCall] = field(default_factory=dict)

    def chunk(
        self, length: int, batch: int = 1, threads: int = 1, vm: bool = False, copy: int = 0
    ) -> BufferedCall:
        """``length`` steps chained by mapaccum, ``batch`` runs mapped (VM: over threads).

        Called with x0 (batch, n), z0 (batch, nz), W (batch * length, p), it returns
        X (batch * length, n), Z and OUT likewise: row b * length + j is step j of run b
        (the state after it, for X and Z). ``vm`` selects the virtual-machine step.

        The JIT code is not thread-safe (concurrent calls of one compiled step came back
        aborted or NaN, in a CasADi thread map and from Python threads alike), so JIT
        batches are mapped serially and concurrent callers each use their own ``copy``,
        a separately compiled library.
        """
        vm = vm or not self.jit
        key = (length, batch, threads, vm, 0 if vm else copy)
        call = self._chunks.get(key)
        if call is None:
            step = self.vm_function if vm else self.jit_copy(copy)
            fn = step.mapaccum("rollout_chunk", length, 2, {})
            if batch > 1:
                fn = fn.map(batch, "thread", threads) if vm else fn.map(batch, "serial")
            lock = self._locks.setdefault(-1 if vm else copy, threading.Lock())
            call = self._chunks[key] = BufferedCall(fn, lock)
        return call

    def jit_copy(self, copy: int) -> ca.Function:
        """JIT step number ``copy`` (0 is ``function``; others are compiled on first use)."""
        if copy == 0 or self.jit_opts is None:
            return self.function
        while len(self._copies) < copy:
            fn = self.vm_function
            inputs = [ca.MX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
            name = f"closed_loop_step_copy{len(self._copies) + 1}"
            outputs = list(fn(*inputs))
            self._copies.append(ca.Function(name, inputs, outputs, self.jit_opts))
        return self._copies[copy - 1]

    def schedule(
        self, t: np.ndarray, p: np.ndarray | None = None, s: np.ndarray | None = None
    ) -> np.ndarray:
        """(N, w) per-step inputs at times t (N,): controller schedule, then (with a
        filter) box, box rates, t, the filter's parameters and live settings.

        p: the parameters, (n_p,) for every step or (N, n_p) one row per step; s: the
        live settings (n_s,), the same at every step."""
        N = len(t)
        blocks = [np.asarray(self.controller.schedule(t), dtype=float).reshape(N, -1)]
        if self.step is not None:
            blocks.append(box_schedule(self.bounds, t))
            blocks.append(np.asarray(t, dtype=float).reshape(-1, 1))
            n_p = self.step.n_params
            P = np.zeros((N, 0)) if p is None else np.asarray(p, dtype=float)
            if P.ndim == 1:
                P = np.broadcast_to(P, (N, P.size))
            if P.shape != (N, n_p):
                raise ValueError(f"params need shape ({n_p},) or ({N}, {n_p}), got {P.shape}")
            blocks.append(P)
            v = np.zeros(0) if s is None else np.asarray(s, dtype=float).reshape(-1)
            blocks.append(np.broadcast_to(v, (N, v.size)))
        return np.hstack(blocks)


class BufferedCall:
    """Evaluate a Function into preallocated NumPy arrays (CasADi's buffer interface).

    Skips the DM conversions of a plain call, which cost more than the compiled step
    itself. A dense (rows, cols) CasADi matrix is column-major, i.e. a C-ordered NumPy
    (cols, rows) array: inputs and outputs are passed and returned transposed that way.
    ``lock`` serialises calls into the same compiled code (it is not thread-safe); the
    outputs are returned as copies, so concurrent callers never share them.
    """

    def __init__(self, fn: ca.Function, lock: threading.Lock) -> None:
        self.fn, self._lock = fn, lock
        self._buffer, self._eval = fn.buffer()
        self._outputs = [np.empty((fn.size2_out(i), fn.size1_out(i))) for i in range(fn.n_out())]
        for i, out in enumerate(self._outputs):
            # the SWIG wrapper takes the buffer alone (it derives the size; the stub is wrong)
            self._buffer.set_res(i, memoryview(out))  # type: ignore[call-arg, arg-type]

    def __call__(self, *inputs: np.ndarray) -> tuple[list[np.ndarray], bool]:
        """(outputs, ok): ok is False when the call failed or its first output is not finite."""
        with self._lock:
            return self._call(inputs)

    def _call(self, inputs: tuple[np.ndarray, ...]) -> tuple[list[np.ndarray], bool]:
        held = []
        for i, value in enumerate(inputs):
            arr = np.ascontiguousarray(value, dtype=float)
            expected = (self.fn.size2_in(i), self.fn.size1_in(i))
            if arr.size != expected[0] * expected[1]:
                raise ValueError(f"input {i} of {self.fn.name()} needs {expected}, got {arr.shape}")
            held.append(arr)  # the buffer keeps a pointer: keep the array alive
            self._buffer.set_arg(i, memoryview(arr))  # type: ignore[call-arg, arg-type]
        # A failed call returns nothing and writes nothing: NaN makes that visible.
        self._outputs[0].fill(np.nan)
        self._eval()
        outputs = [out.copy() for out in self._outputs]
        return outputs, bool(np.isfinite(outputs[0]).all())


def box_schedule(bounds: InputBounds, t: np.ndarray) -> np.ndarray:
    """(N, 4 q) of [lower, upper, lower rate, upper rate] at each t, as ``bounds`` gives them."""
    if not bounds.is_time_varying:
        row = np.concatenate([*bounds.at(0.0), *bounds.rate(0.0)])
        return np.broadcast_to(row, (len(t), row.size))
    return np.array([np.concatenate([*bounds.at(ti), *bounds.rate(ti)]) for ti in t])


def compile_step(
    system: ControlAffineSystem,
    controller: Any,
    safety_filter: Any,
    dt: float,
    mode: CompileMode,
) -> CompiledStep:
    """Build the step Function; NotCompilableError if a part has no symbolic form.

    The filter enters through its one step Function (docs/architecture.md): the rollout
    evaluates exactly what :meth:`hocbf.SafetyFilter.solve` evaluates.
    """
    if not isinstance(controller, CompilableController):
        raise NotCompilableError(
            f"the nominal controller ({type(controller).__name__}) has no symbolic form: the "
            "compiled rollout needs an object with initial_state(), schedule(t) and "
            "compiled_step(x, z, w, dt) (protocol hocbf.sim.compiled_step.CompilableController, "
            "implemented by hocbf.controllers.PID); a plain Python callable runs in "
            "hocbf.simulate"
        )
    step = None
    if safety_filter is not None:
        if not isinstance(safety_filter, SafetyFilter):
            raise NotCompilableError(
                f"the compiled rollout runs hocbf's safety filters (SafetyFilter); got "
                f"{type(safety_filter).__name__}: use hocbf.simulate for other filters"
            )
        if safety_filter.solver != "daqp":
            raise NotCompilableError(
                f"the compiled rollout solves the QP with DAQP inside CasADi, but the filter "
                f"uses solver={safety_filter.solver!r}; build the filter with solver='daqp' or "
                "use hocbf.simulate"
            )
        step = safety_filter.step
    started = time.perf_counter()
    n, q = system.n_states, system.n_controls
    nz = int(np.asarray(controller.initial_state()).size)
    p_c = int(np.asarray(controller.schedule(np.zeros(1))).size)
    x, z = ca.SX.sym("x", n), ca.SX.sym("z", nz)
    w_c = ca.SX.sym("w_ctrl", p_c)
    u_nom, z_next = controller.compiled_step(x, z, w_c, dt)
    u_nom, z_next = ca.vec(ca.SX(u_nom)), ca.vec(ca.SX(z_next))
    if u_nom.shape != (q, 1) or z_next.shape != (nz, 1):
        raise NotCompilableError(
            f"{type(controller).__name__}.compiled_step returned shapes {u_nom.shape} and "
            f"{z_next.shape}, expected ({q}, 1) and ({nz}, 1)"
        )
    if step is None:
        terms = ca.Function("terms", [x, z, w_c], [u_nom, z_next])
        w_all, filter_inputs = w_c, 0
    else:
        extra = [ca.SX.sym(name, size) for name, size in (
            ("lo", q), ("hi", q), ("dlo", q), ("dhi", q), ("t", 1), ("p", step.n_params),
            ("s", len(step.settings)),
        )]  # fmt: skip
        lo, hi, dlo, dhi, t, p, s = extra
        H, f, At, blower, bupper, use_qp, u_pass, flags, diag = step.function(
            t, x, u_nom, lo, hi, dlo, dhi, p, s
        )
        # A step with non-finite QP data is left to the numeric driver (FAILED, named):
        # the compiled QP gets harmless data (DAQP failing would abort the JIT chunk).
        bad = flags[1] < 0.5
        f = ca.if_else(bad, ca.SX.zeros(f.shape), f)
        At = ca.if_else(bad, ca.SX.zeros(At.shape), At)
        rows = blower[step.nz :]
        blower = ca.vertcat(
            blower[: step.nz], ca.if_else(bad, -ca.inf * ca.DM.ones(rows.shape), rows)
        )
        w_all = ca.vertcat(w_c, *extra)
        filter_inputs = w_all.numel() - p_c
        terms = ca.Function(
            "terms",
            [x, z, w_all],
            [u_nom, z_next, H, f, At, blower, bupper, use_qp, u_pass, flags, diag],
        )
    opts = None if mode is CompileMode.VM else jit_options()
    if opts is None and mode is CompileMode.JIT:
        raise NotCompilableError(
            "compile='jit' needs a C compiler (gcc or cc on PATH) and the DAQP headers of the "
            "CasADi wheel; use compile='auto' to fall back to CasADi's virtual machine"
        )
    args = (system, terms, step, n, nz, w_all.numel(), p_c, q, dt)
    vm_function, layout = _step_function(*args, None)
    function = vm_function if opts is None else _step_function(*args, opts)[0]
    return CompiledStep(
        function=function,
        vm_function=vm_function,
        layout=layout,
        step=step,
        n_filter_inputs=filter_inputs,
        jit=opts is not None,
        jit_opts=opts,
        compile_s=time.perf_counter() - started,
        controller=controller,
        bounds=None if safety_filter is None else safety_filter.bounds,
    )


def _step_function(
    system: ControlAffineSystem,
    terms: ca.Function,
    step: FilterStep | None,
    n: int,
    nz: int,
    p: int,
    p_c: int,
    q: int,
    dt: float,
    opts: dict[str, Any] | None,
) -> tuple[ca.Function, Outputs]:
    """The MX step: SX terms, the DAQP conic, the clip and RK4; JIT-compiled with ``opts``."""
    x, z, w = ca.MX.sym("x", n), ca.MX.sym("z", nz), ca.MX.sym("w", p)
    rk4 = rk4_step_function(system)
    layout = Outputs()
    if step is None:
        u_nom, z_next = terms(x, z, w)
        u = u_nom
        layout.add("u", u)
        layout.add("u_nom", u_nom)
    else:
        u_nom, z_next, _, f, At, blower, bupper, use_qp, u_pass, flags, diag = terms(x, z, w)
        n_z, k = step.nz, step.k
        box = w[p_c : p_c + 4 * q]
        lo, hi = box[:q], box[q : 2 * q]
        t = w[p_c + 4 * q]
        rest = w[p_c + 4 * q + 1 :]
        # H is constant (FilterStep.hessian): a diagonal one keeps DAQP's diagonal factor
        H = step.hessian
        diagonal = bool(np.all(np.diag(np.diag(H)) == H))
        h_sparsity = ca.Sparsity.diag(n_z) if diagonal else ca.Sparsity.dense(n_z, n_z)
        solver = ca.conic(
            "filter_qp",
            "daqp",
            {"h": h_sparsity, "a": ca.Sparsity.dense(k, n_z)},
            {"error_on_fail": False},
        )
        h = ca.DM(ca.diag(ca.DM(np.diag(H)))) if diagonal else ca.DM(H)
        sol = solver(h=h, g=f, a=At.T, lba=blower[n_z:], uba=ca.inf, lbx=blower[:n_z],
                     ubx=bupper[:n_z])  # fmt: skip
        z_qp = sol["x"]
        # A verified point is clipped into the box (removes round-off only), as the driver does.
        u = ca.if_else(use_qp, ca.fmin(ca.fmax(z_qp[:q], lo), hi), u_pass)
        z_post = ca.if_else(use_qp, z_qp, ca.vertcat(u_pass, ca.DM.zeros(n_z - q)))
        post = step.post_function(t, x, u_nom, *[box[i * q : (i + 1) * q] for i in range(4)],
                                  rest[: step.n_params], rest[step.n_params :], z_post)  # fmt: skip
        for name, expr in (
            ("u", u), ("u_nom", u_nom), ("z", z_qp), ("lam_a", sol["lam_a"]),
            ("lam_x", sol["lam_x"]), ("f", f), ("At", At), ("blower", blower),
            ("bupper", bupper), ("use_qp", use_qp), ("flags", flags), ("diag", diag),
            ("post", post),
        ):  # fmt: skip
            layout.add(name, expr)
    x_next = rk4(x, u, dt)
    outputs = [x_next, z_next, layout.vector()]
    fn = ca.Function("closed_loop_step", [x, z, w], outputs, opts or {})
    return fn, layout
