"""A fixed-size QP whose data live in preallocated arrays, solved by DAQP and verified.

The per-step path of the safety filters: the filter's compiled terms write H, q, A, the
box and the rows straight into these arrays, one DAQP call solves (through ctypes where
:mod:`hocbf.qp.daqp_direct` allows it), and the verdict of :mod:`hocbf.qp.measure`
(:func:`~hocbf.qp.measure.verdict_function`: the data check, the residual and the KKT
conditions with DAQP's multipliers -- the rule the compiled rollout's step applies)
decides whether DAQP's answer is trusted, so a step allocates only what it returns.
Every answer it does not trust goes through the general :func:`hocbf.qp.solve.verify`
on a :class:`QP` copy, with the same statuses and reasons as :func:`hocbf.qp.solve_qp`
(the rollout hands such a step to the same code).

Before DAQP runs, one small compiled Function divides every row by its scale
:func:`hocbf.qp.problem.row_scales` into private buffers, which DAQP and the verdict read
(the filters' own buffers keep the unscaled rows); a filter's step writes its rows
divided by that scale already (``scaled_rows``), and the scale of such a row is 1.
Non-finite data reach DAQP, which always returns, but never an OPTIMAL.

Layout (DAQP's): ``blower <= [u; A u] <= bupper``, the first n entries the box.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from hocbf.core.compiled import CompiledFunction, CompileMode, find_compiler
from hocbf.errors import DimensionError
from hocbf.qp.backends import daqp_result, load_backend
from hocbf.qp.daqp_direct import direct_solver
from hocbf.qp.measure import LOOP_ROWS, unit_rows, verdict_function
from hocbf.qp.problem import QP, QPSolution, QPStatus
from hocbf.qp.solve import OPTIMAL_REASON, verify


class PreparedQP:
    """``min 1/2 u'Hu + f'u  s.t.  c <= A u,  lower <= u <= upper`` in fixed buffers.

    Not re-entrant: one instance serves one caller at a time (its buffers are shared).

    Args:
        n: number of inputs.
        k: number of general rows (>= 0).
        row_names: k labels, for messages.
        scaled_rows: the caller writes every row divided by its scale (``a_i / s_i``,
            ``c_i / s_i``, :func:`hocbf.qp.problem.row_scales`); then no copy is scaled.
        compile: how the verdict runs (:class:`~hocbf.core.compiled.CompileMode`).
        hessian: (n, n) a constant H (a filter's weight), written into ``H`` once and never
            changed: its products fold into the verdict, which is then exactly the
            rollout's (``verdict_function(n, k, hessian)``); None: H is data.

    Attributes (write them in place, never rebind):
        H: (n, n), the identity unless changed; symmetric (the QP contract: the verdict
            reads its transpose).
        f: (n,) linear term (``-u_nom`` for the safety filters).
        A: (k, n) rows, C-contiguous.
        blower: (n + k,) ``[lower; c]``.
        bupper: (n + k,) ``[upper; +inf...]``.
        residual: :func:`hocbf.qp.residual` of the last point :meth:`solve_point` accepted.
    """

    def __init__(
        self,
        n: int,
        k: int,
        row_names: tuple[str, ...] = (),
        scaled_rows: bool = False,
        compile: CompileMode | str = "vm",
        hessian: np.ndarray | None = None,
    ) -> None:
        for name, value, least in (("n", n, 1), ("k", k, 0)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
                raise DimensionError(f"{name} must be an integer >= {least}, got {value!r}")
        if row_names and len(row_names) != k:
            raise DimensionError(
                f"row_names must be empty or have k = {k} labels, got {row_names!r}"
            )
        n, k = int(n), int(k)
        self.n, self.k, self.row_names = n, k, tuple(row_names)
        self.H = np.eye(n)
        self.f = np.zeros(n)
        self.bupper = np.zeros(n + k)
        self.bupper[n:] = np.inf
        if scaled_rows:  # the writer states rows at unit inf-norm already (a filter's step)
            self._prepare = None
            a_scaled, blower_scaled = np.zeros(n * k), np.zeros(n + k)
            a_flat, self.blower = a_scaled, blower_scaled
        else:
            prepare = CompiledFunction(_prepare_function(n, k), compile="vm")
            self._prepare = prepare
            a_flat, self.blower = prepare.inputs
            a_scaled, blower_scaled = prepare.outputs
        self.A = a_flat.reshape(k, n)
        # DAQP's multipliers (box first) land here; the verdict reads them in place
        self._lam = np.zeros(n + k)
        key = None
        if hessian is not None:
            self.H[:] = hessian  # raises for a wrong shape
            key = self.H.tobytes()
        inputs = (self.f, a_scaled, blower_scaled, self.bupper, None, self._lam[n:],
                  self._lam[:n])  # fmt: skip
        if key is None:
            inputs = (self.H.reshape(-1), *inputs)
        # the VM and a few rows run the SX form faster; generated C of the MX form compiles
        # in a time that does not grow with k (the same values)
        mode = CompileMode.parse(compile)
        vm = mode is CompileMode.VM or (mode is CompileMode.AUTO and find_compiler() is None)
        symbols = ca.SX if vm or k < LOOP_ROWS else ca.MX
        verdict = _verdict_function(n, k, key, symbols)
        check = CompiledFunction(verdict, compile=compile, inputs=inputs)
        self._check = check
        self._u = check.inputs[-3]
        self._verdict, self._clipped = check.outputs
        self.residual = math.nan
        # DAQP copies sense into its own workspace, so one zero array serves every call.
        self._sense = np.zeros(n + k, dtype=np.intc)
        self._daqp = load_backend("daqp")
        # DAQP reads the scaled rows; the direct call writes the point and the multipliers
        # straight into the verdict's inputs.
        self._A_scaled = a_scaled.reshape(k, n)
        self._blower_scaled = blower_scaled
        self._direct = direct_solver(
            self.H,
            self.f,
            self._A_scaled,
            self.bupper,
            blower_scaled,
            self._sense,
            self._u,
            self._lam,
        )
        self._raw: tuple[np.ndarray | None, int, int | None] | None = (None, 0, None)

    @property
    def lower(self) -> np.ndarray:
        return self.blower[: self.n]

    @property
    def upper(self) -> np.ndarray:
        return self.bupper[: self.n]

    def solve_point(self) -> np.ndarray | None:
        """Solve with DAQP; the point clipped to the box (a new array) if DAQP reports
        optimal and :mod:`hocbf.qp.measure`'s verdict trusts it, else None (then see
        :meth:`solution`)."""
        if self._prepare is not None:
            self._prepare.evaluate()
        direct = self._direct
        if direct is not None:
            direct.solve()
            exitflag = direct.exitflag
            self._raw = None  # solution() reads the rest from the direct call's result
        else:
            x, _, exitflag, info = self._daqp.solve(
                self.H, self.f, self._A_scaled, self.bupper, self._blower_scaled, self._sense
            )
            self._raw = (x, exitflag, info["iterations"])
            if exitflag > 0:
                self._u[:] = x
                # no multipliers, no KKT check: NaN fails it (the claim goes to verify)
                self._lam[:] = info.get("lam", math.nan)
        if exitflag <= 0:
            return None
        self._check.evaluate()
        res, verified = self._verdict.tolist()
        if verified > 0.5:
            self.residual = res
            # The residual is verified <= PRIMAL_TOL; clipping removes only that round-off.
            return self._clipped.copy()
        return None

    def solution(self, snapshot: QP | None = None) -> QPSolution:
        """The verified :class:`QPSolution` of the last solve, as :func:`solve_qp` gives it
        (``snapshot``: a :meth:`snapshot` the caller already holds)."""
        if self._raw is None:
            direct = self._direct
            x, exitflag, iterations = None, direct.exitflag, direct.iterations
        else:
            x, exitflag, iterations = self._raw
        if x is None and exitflag > 0:
            x = self._u.copy()
        qp = self.snapshot() if snapshot is None else snapshot
        return verify(qp, daqp_result(x, exitflag, iterations), "daqp")

    def solve(self) -> QPSolution:
        """Solve and verify; same contract as :func:`hocbf.qp.solve_qp` (u not clipped)."""
        if self.solve_point() is not None:
            return QPSolution(
                QPStatus.OPTIMAL,
                self._u.copy(),
                self.residual,
                "daqp",
                OPTIMAL_REASON,
                self._direct.iterations if self._raw is None else self._raw[2],
            )
        return self.solution()

    def snapshot(self) -> QP:
        """A :class:`QP` holding copies of the current data."""
        n = self.n
        return QP(
            self.H.copy(),
            self.f.copy(),
            self.A.copy(),
            self.blower[n:].copy(),
            self.blower[:n].copy(),
            self.bupper[:n].copy(),
            self.row_names,
        )


@functools.cache
def _prepare_function(n: int, k: int) -> ca.Function:
    """(A row-major, blower) -> (A scaled, blower scaled): row i and c_i divided by its
    scale (:func:`hocbf.qp.measure.row_scale`), the box part copied."""
    a_flat = ca.SX.sym("A", n * k)
    lo = ca.SX.sym("blower", n + k)
    rows, rhs = unit_rows(ca.reshape(a_flat, n, k).T, lo[n:])
    outputs = [ca.densify(ca.vec(rows.T)), ca.densify(ca.vertcat(lo[:n], rhs))]
    return ca.Function("qp_prepare", [a_flat, lo], outputs)


@functools.cache  # one per size (and H): prepared QPs alike share their compiled code
def _verdict_function(
    n: int, k: int, hessian: bytes | None = None, symbols: type = ca.MX
) -> ca.Function:
    """([H,] f, scaled A row-major, scaled blower, bupper, u, lam_a, lam_x), every input a
    flat vector -> ([residual, verified], u clipped to the box):
    :func:`hocbf.qp.measure.verdict_function` (A row-major is its At column-major, H is
    read as symmetric) and the clip. ``hessian``: a constant H (its bytes, row-major),
    folded in; the H input is then left out. ``symbols``: ``ca.MX`` (whole-vector
    operations: loops in C, so gcc's time does not grow with k) or ``ca.SX`` (one
    instruction list: faster in CasADi's VM), the same values."""
    f, a_flat = symbols.sym("f", n), symbols.sym("A", n * k)
    lo, hi, u = symbols.sym("blower", n + k), symbols.sym("bupper", n + k), symbols.sym("u", n)
    lam_a, lam_x = symbols.sym("lam_a", k), symbols.sym("lam_x", n)
    inputs = [f, a_flat, lo, hi, u, lam_a, lam_x]
    args = [f, ca.reshape(a_flat, n, k), lo, hi, u, lam_a, lam_x]
    if hessian is None:
        h_flat = symbols.sym("H", n * n)
        inputs, args = [h_flat, *inputs], [ca.reshape(h_flat, n, n), *args]
        verdict = verdict_function(n, k, symbols=symbols)
    else:
        verdict = verdict_function(n, k, np.frombuffer(hessian).reshape(n, n), symbols)
    residual, verified = verdict.call(args)
    clipped = ca.fmin(ca.fmax(u, lo[:n]), hi[:n])
    outputs = [ca.vertcat(residual, verified), clipped]
    options = {"cse": True} if symbols is ca.MX else {}
    return ca.Function("qp_fast_verdict", inputs, outputs, options)
