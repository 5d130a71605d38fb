"""One closed-loop step (nominal controller + safety filter + RK4) as a CasADi Function.

The step maps (x_k, z_k, w_k) to (x_{k+1}, z_{k+1}, out_k): z is the controller's state,
w_k the step's time-only inputs (the controller's schedule and the input box with its
rates, evaluated numerically per step exactly as the Python path evaluates them), and
out_k the applied and nominal inputs, the filter's diagnostics and the step's verdict.
The verdict is computed in the step from the QP data (the residual of
:mod:`hocbf.qp.measure` and the KKT conditions with the solver's multipliers),
independently of what DAQP claimed, so the rollout only reads one code per step. This
module builds the step (:func:`compile_step`, the halves around the QP); the VM graphs
are in :mod:`hocbf.sim.step_graph`, the built step's object (chunks, compilation) in
:mod:`hocbf.sim.step_library`.

With a C compiler the step's halves and the chunk loop of :mod:`hocbf.sim.chunk_loop`
(which calls DAQP between them) go through :mod:`hocbf.core.compiled` (its flags, its
cache, its check against the VM, :class:`hocbf.CompileError`; DAQP linked from the
CasADi wheel); otherwise CasADi's virtual machine evaluates the step with DAQP as its
``conic`` plugin, chained over a chunk by ``mapaccum``.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.compiled import CompileMode
from hocbf.core.system import ControlAffineSystem
from hocbf.errors import NotCompilableError
from hocbf.filters.base import SafetyFilter
from hocbf.filters.native_step import as_mx
from hocbf.filters.step import FilterStep
from hocbf.qp.measure import LOOP_ROWS, finite, verdict_function, violation_function
from hocbf.qp.verify import PRIMAL_TOL
from hocbf.sim.outputs import Outputs
from hocbf.sim.plant import rk4_step_function
from hocbf.sim.step_graph import (  # noqa: F401 (CompilableController, REASONS re-exported)
    REASONS,
    CompilableController,
    Verdict,
    conic_step,
    unfiltered_step,
)
from hocbf.sim.step_library import CompiledStep, VMGraph, box_schedule  # noqa: F401


def compile_step(
    system: ControlAffineSystem,
    controller: Any,
    safety_filter: Any,
    dt: float,
    mode: CompileMode,
    check_at: Sequence[np.ndarray] | None = None,
) -> CompiledStep:
    """Build the step Function; NotCompilableError if a part has no symbolic form.

    The filter enters through its one step Function (docs/architecture.md): the rollout
    evaluates exactly what :meth:`hocbf.SafetyFilter.solve` evaluates. Unless ``mode`` is
    VM the step is compiled (see :meth:`CompiledStep.compile`) and checked at
    ``check_at`` = (x, z, w), by default the origin, the controller's initial state and
    the inputs at t = 0 with zero parameters (the rollout passes its own first step).

    Raises:
        NotCompilableError: as above. CompileError: ``mode`` JIT and no working compiler.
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
        f, At, blower = _mask(step.nz, flags, f, At, blower)
        w_all = ca.vertcat(w_c, *extra)
        filter_inputs = w_all.numel() - p_c
        terms = ca.Function(
            "terms",
            [x, z, w_all],
            [u_nom, z_next, H, f, At, blower, bupper, use_qp, u_pass, flags, diag],
        )
    p_all = w_all.numel()
    pre = post = post_fallback = None
    if step is None:
        vm_function, layout = unfiltered_step(system, terms, n, nz, p_all, dt)
        graph = VMGraph(lambda: vm_function)
    else:  # the step's first half for the C loop, every output dense
        symbols = terms.sx_in()
        pre = ca.Function("hocbf_pre", symbols, [ca.densify(v) for v in terms.call(symbols)])
        loops = step.k >= LOOP_ROWS  # the verdict as loops where the rows make C grow
        if step.c_function is not step.function:  # and the step's block copies
            pre = _native_pre(pre, step, (x, z, w_c), (u_nom, z_next), extra, p_c)
        post, post_fallback, layout = post_functions(system, step, n, p_all, p_c, q, dt)
        graph = VMGraph(functools.partial(conic_step, terms, step, post, n, nz, p_all))
        # the C loop's halves: the same values, the QP checks as loops (compiled only)
        if loops:
            post, post_fallback, _ = post_functions(system, step, n, p_all, p_c, q, dt, True)
    compiled = CompiledStep(
        graph=graph,
        layout=layout,
        step=step,
        n_filter_inputs=filter_inputs,
        jit=False,
        compile_s=0.0,
        controller=controller,
        bounds=None if safety_filter is None else safety_filter.bounds,
        pre=pre,
        post=post,
        post_fallback=post_fallback,
        sizes=(n, nz, p_all, layout.size),
    )
    if mode is not CompileMode.VM:
        if check_at is None:
            check_at = (np.zeros(n), controller.initial_state(), _default_inputs(compiled))
        compiled.compile(mode, check_at)
    compiled.compile_s = time.perf_counter() - started
    return compiled


def _native_pre(
    pre: ca.Function, step: FilterStep, inputs: tuple, controller: tuple, extra: list,
    p_c: int,
) -> ca.Function:  # fmt: skip
    """``pre`` as an MX Function that calls the filter's ``step.native`` (its parts'
    outputs copied as blocks, so gcc's time on it grows linearly in the barriers) between
    the controller's terms (an SX Function) and the mask of a step with non-finite QP
    data (MX loops), the same operations as ``pre``'s: the same values."""
    x, z, w_c = inputs
    mx = [ca.MX.sym(pre.name_in(i), pre.sparsity_in(i)) for i in range(pre.n_in())]
    X, Z, W = mx
    u_nom, z_next = ca.Function("hocbf_pre_ctrl", [x, z, w_c], list(controller)).call(
        [X, Z, W[:p_c]]
    )
    pieces, at = [], p_c
    for v in extra:
        pieces.append(W[at : at + v.numel()])
        at += v.numel()
    lo, hi, dlo, dhi, t, p, s = pieces
    H, f, At, blower, bupper, use_qp, u_pass, flags, diag = step.native.call(
        [t, X, u_nom, lo, hi, dlo, dhi, p, s]
    )
    f, At, blower = _mask(step.nz, flags, f, At, blower)  # as MX: the same operations
    outs = [u_nom, z_next, H, f, At, blower, bupper, use_qp, u_pass, flags, diag]
    return ca.Function("hocbf_pre", mx, [ca.densify(v) for v in outs])


def _mask(nz: int, flags: Any, f: Any, At: Any, blower: Any) -> list[Any]:
    """A step with non-finite QP data is left to the numeric driver (FAILED, named): the
    compiled QP gets harmless data (DAQP failing would abort the JIT chunk)."""
    bad = flags[1] < 0.5  # SX or MX (the same expression either way)
    f = ca.if_else(bad, type(f).zeros(f.shape), f)
    At = ca.if_else(bad, type(At).zeros(At.shape), At)
    rows = blower[nz:]
    blower = ca.vertcat(blower[:nz], ca.if_else(bad, -ca.inf * ca.DM.ones(rows.shape), rows))
    return [f, At, blower]


def _default_inputs(compiled: CompiledStep) -> np.ndarray:
    """One schedule row at t = 0 with zero parameters and the filter's live settings."""
    step = compiled.step
    if step is None:
        return compiled.schedule(np.zeros(1))[0]
    settings = np.array([s.default for s in step.settings])
    return compiled.schedule(np.zeros(1), np.zeros(step.n_params), settings)[0]


def post_functions(
    system: ControlAffineSystem, step: FilterStep, n: int, p: int, p_c: int, q: int, dt: float,
    loops: bool = False,
) -> tuple[ca.Function, ca.Function, Outputs]:  # fmt: skip
    """The step after the QP, in SX, and its fallback form, with one layout.

    ``loops``: the verdict is a call of its MX form (whole-vector loops in the generated
    C, which then does not grow with the rows; for a step that is compiled) instead of
    its SX form inlined (faster in CasADi's VM); the same values.

    ``hocbf_post``: (x, w, u_nom, f, At, blower, bupper, use_qp, u_pass, flags, diag, z_qp,
    lam_a, lam_x) -> (x_next, out): the verdict, the clip, the post diagnostics and RK4
    (the VM graph calls it after the conic, the C loop after DAQP).

    ``hocbf_post_fallback``: the same inputs with ``s_lv`` in place of the multipliers,
    for a QP certified infeasible with least violation s_lv whose fallback point is z_qp
    (the C loop's, :mod:`hocbf.runtime`): the checks of qp.verify.closest_least_violation decide --
    z_qp in the box up to 1e-9 (then clipped) and its row violation s <= s_lv +
    PRIMAL_TOL max(1, s_lv) -- giving Verdict.FALLBACK, else UNVERIFIED_QP (Python redoes
    the step). The block ``least_violation`` holds [s_lv, s] there, zeros otherwise.
    """
    n_z, k = step.nz, step.k
    x, w, u_nom = ca.SX.sym("x", n), ca.SX.sym("w", p), ca.SX.sym("u_nom", q)
    f, At = ca.SX.sym("f", n_z), ca.SX.sym("At", n_z, k)
    blower, bupper = ca.SX.sym("blower", n_z + k), ca.SX.sym("bupper", n_z + k)
    use_qp, u_pass = ca.SX.sym("use_qp"), ca.SX.sym("u_pass", q)
    flags, diag = ca.SX.sym("flags", 2), ca.SX.sym("diag", step.function.nnz_out(8))
    z_qp, lam_a, lam_x = ca.SX.sym("z_qp", n_z), ca.SX.sym("lam_a", k), ca.SX.sym("lam_x", n_z)
    s_lv = ca.SX.sym("s_lv")
    box = w[p_c : p_c + 4 * q]
    lo, hi = box[:q], box[q : 2 * q]
    t = w[p_c + 4 * q]
    rest = w[p_c + 4 * q + 1 :]

    def finish(u, z_post, code, residual, lv):
        post = step.post_function(t, x, u_nom, *[box[i * q : (i + 1) * q] for i in range(4)],
                                  rest[: step.n_params], rest[step.n_params :], z_post)  # fmt: skip
        x_next = rk4_step_function(system)(x, u, dt)
        code = ca.if_else(flags[1] < 0.5, float(Verdict.NON_FINITE_QP), code)
        code = ca.if_else(
            finite(ca.vertcat(x_next, u, u_nom)) < 0.5, float(Verdict.NON_FINITE), code
        )
        layout = Outputs()
        for name, expr in (
            ("u", u), ("u_nom", u_nom), ("verdict", code), ("use_qp", use_qp),
            ("flags", flags), ("residual", residual), ("diag", diag), ("post", post),
            ("least_violation", lv),
        ):  # fmt: skip
            layout.add(name, expr)
        return [ca.densify(x_next), ca.densify(layout.vector())], layout

    common = [x, w, u_nom, f, At, blower, bupper, use_qp, u_pass, flags, diag, z_qp]
    # The verdict from the QP data and DAQP's point and multipliers (hocbf.qp.measure).
    verdict = verdict_function(n_z, k, step.hessian, ca.MX if loops else ca.SX)
    qp_args = [f, At, blower, bupper, z_qp, lam_a, lam_x]
    if loops:  # placeholders: the MX Function around calls the MX verdict
        residual, verified = ca.SX.sym("residual"), ca.SX.sym("verified")
    else:
        residual, verified = verdict.call(qp_args)
    # A verified point is clipped into the box (removes round-off only), as the driver does.
    u = ca.if_else(use_qp, ca.fmin(ca.fmax(z_qp[:q], lo), hi), u_pass)
    z_post = ca.if_else(use_qp, z_qp, ca.vertcat(u_pass, ca.DM.zeros(n_z - q)))
    unverified = ca.logic_and(use_qp, verified < 0.5)
    code = ca.if_else(unverified, float(Verdict.UNVERIFIED_QP), float(Verdict.TRUSTED))
    outputs, layout = finish(u, z_post, code, residual, ca.SX.zeros(2))
    if loops:  # the MX inputs f, At, blower, bupper, z_qp, lam_a, lam_x
        picks = (3, 4, 5, 6, 11, 12, 13)
        post = _around("hocbf_post", [*common, lam_a, lam_x], outputs, [residual, verified],
                       lambda mx: verdict.call([mx[i] for i in picks]))  # fmt: skip
    else:
        post = ca.Function("hocbf_post", [*common, lam_a, lam_x], outputs)
    # The fallback point: clipped into the whole box (u and extra variables), as
    # qp.verify._into_box does, after checking that it left the box by round-off only.
    z_lo, z_hi = blower[:n_z], bupper[:n_z]
    outside = ca.mmax(ca.vertcat(0.0, z_lo - z_qp, z_qp - z_hi))
    z_clip = ca.fmin(ca.fmax(z_qp, z_lo), z_hi)
    violation = violation_function(n_z, k, ca.MX if loops else ca.SX)
    s_fb = ca.SX.sym("s_fb") if loops else violation.call([At, blower, z_clip])[0]
    fb_ok = ca.logic_and(outside <= 1e-9, s_fb <= s_lv + PRIMAL_TOL * ca.fmax(1.0, s_lv))
    code = ca.if_else(fb_ok, float(Verdict.FALLBACK), float(Verdict.UNVERIFIED_QP))
    u = ca.fmin(ca.fmax(z_clip[:q], lo), hi)
    outputs, _ = finish(u, z_clip, code, ca.SX(np.nan), ca.vertcat(s_lv, s_fb))
    if not loops:
        fallback = ca.Function("hocbf_post_fallback", [*common, s_lv], outputs)
        return post, fallback, layout

    def clipped_violation(mx: list) -> list:
        z_in, lo_in, hi_in = mx[11], mx[5][:n_z], mx[6][:n_z]
        return violation.call([mx[4], mx[5], ca.fmin(ca.fmax(z_in, lo_in), hi_in)])

    fallback = _around("hocbf_post_fallback", [*common, s_lv], outputs, [s_fb], clipped_violation)
    return post, fallback, layout


def _around(
    name: str, inputs: list[ca.SX], outputs: list[ca.SX], held: list[ca.SX], compute: Any
) -> ca.Function:
    """``inputs`` -> ``outputs`` (SX in ``inputs`` and the placeholders ``held``) as an MX
    Function: ``compute`` (MX inputs -> the held values, e.g. a call of the MX verdict)
    and one SX Function for the rest, entries that are inputs copied as blocks
    (:func:`hocbf.filters.native_step.as_mx`): the same operations, the same values."""
    mx = [ca.MX.sym(f"i{i}", v.sparsity()) for i, v in enumerate(inputs)]
    values = compute(mx)
    return ca.Function(name, mx, as_mx(f"{name}_core", [*inputs, *held], [*mx, *values], outputs))
