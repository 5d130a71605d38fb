"""The compiled rollout's step as CasADi graphs: the controller protocol, the verdict codes,
the VM forms.

A filtered step is two SX halves around the QP -- ``hocbf_pre`` (controller and the
filter's QP data) and ``hocbf_post`` (the verdict of :mod:`hocbf.qp.measure`, the clip,
the post diagnostics, RK4), both built in :mod:`hocbf.sim.compiled_step` -- which the C
chunk loop calls around DAQP, and, for CasADi's virtual machine, one MX graph with DAQP
as a ``conic`` node between them (:func:`conic_step`).
"""

from __future__ import annotations

import enum
from typing import Protocol, runtime_checkable

import casadi as ca
import numpy as np

from hocbf.core.system import ControlAffineSystem
from hocbf.filters.step import FilterStep
from hocbf.qp.measure import finite
from hocbf.sim.outputs import Outputs
from hocbf.sim.plant import rk4_step_function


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


class Verdict(enum.IntEnum):
    """The step's verdict (output ``verdict``); anything but TRUSTED goes to Python."""

    TRUSTED = 0
    NON_FINITE = 1  # the next state, u or u_nom is not finite
    NON_FINITE_QP = 2  # the step's QP data are not finite (the driver names the entry)
    UNVERIFIED_QP = 3  # the point fails the residual or the KKT check (infeasible, failed)
    # certified infeasible in C (closed-form least violation) and the relaxed QP's point
    # passed closest_least_violation's checks: trusted, kept unless on_infeasible="raise"
    FALLBACK = 4


# the codes as plain ints, for comparing whole arrays of them (4x faster than a member)
TRUSTED_CODE, FALLBACK_CODE = int(Verdict.TRUSTED), int(Verdict.FALLBACK)

REASONS = {
    Verdict.FALLBACK: "unverified_qp",  # a fallback step handed to Python (raise policy)
    Verdict.NON_FINITE: "non_finite",
    Verdict.NON_FINITE_QP: "non_finite_qp",
    Verdict.UNVERIFIED_QP: "unverified_qp",
}
"""The rollout's name (``metadata["rollout"]["python_reasons"]``) of each verdict."""


def unfiltered_step(
    system: ControlAffineSystem, terms: ca.Function, n: int, nz: int, p: int, dt: float
) -> tuple[ca.Function, Outputs]:
    """The step without a filter (controller, RK4; u = u_nom) and its layout."""
    x, z, w = ca.MX.sym("x", n), ca.MX.sym("z", nz), ca.MX.sym("w", p)
    layout = Outputs()
    u_nom, z_next = terms(x, z, w)
    u = u_nom
    x_next = rk4_step_function(system)(x, u, dt)
    code = ca.if_else(
        finite(ca.vertcat(x_next, u)), float(Verdict.TRUSTED), float(Verdict.NON_FINITE)
    )
    for name, expr in (("u", u), ("u_nom", u_nom), ("verdict", code)):
        layout.add(name, expr)
    return _closed_loop(x, z, w, x_next, z_next, layout), layout


def conic_step(
    terms: ca.Function, step: FilterStep, post: ca.Function, n: int, nz: int, p: int
) -> ca.Function:
    """The filtered step as one MX graph for CasADi's virtual machine: the SX terms, DAQP
    as CasADi's ``conic`` node, then ``post`` (``compiled_step.post_functions``: the verdict, the
    clip and RK4). The compiled C loop calls the halves and DAQP itself instead, so this
    graph is built only where the VM evaluates it (VM chunks, the loop's check)."""
    x, z, w = ca.MX.sym("x", n), ca.MX.sym("z", nz), ca.MX.sym("w", p)
    u_nom, z_next, _, f, At, blower, bupper, use_qp, u_pass, flags, diag = terms(x, z, w)
    n_z, k = step.nz, step.k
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
    qp = (u_nom, f, At, blower, bupper, use_qp, u_pass, flags, diag)
    x_next, out = post(x, w, *qp, sol["x"], sol["lam_a"], sol["lam_x"])
    return ca.Function(
        "closed_loop_step", [x, z, w], [ca.densify(v) for v in (x_next, z_next, out)]
    )


def _closed_loop(x: ca.MX, z: ca.MX, w: ca.MX, x_next: ca.MX, z_next: ca.MX, layout: Outputs):
    """The step Function; every output dense (buffers and compiled code assume it)."""
    outputs = [ca.densify(v) for v in (x_next, z_next, layout.vector())]
    return ca.Function("closed_loop_step", [x, z, w], outputs)
