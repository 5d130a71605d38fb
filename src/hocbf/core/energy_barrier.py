"""The energy-based barrier of Euler-Lagrange systems (paper Definition 9, eqs. 49-54)."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np

from hocbf.core.barrier import HOCBF
from hocbf.core.bounds import InputBounds
from hocbf.core.class_k import Linear, Power
from hocbf.core.euler_lagrange import EulerLagrangeSystem
from hocbf.core.feasibility import FeasibilityConstraint, FeasibilityForm
from hocbf.errors import ModelParameterError

# Where b_F comes from: the energy barrier b_D (paper) or the row QP (55) holds.
B_F_SOURCES = ("energy", "row")
# Relative tolerance of the M' - 2C skew check at sample states.
_SKEW_TOL = 1e-8


class EnergyBarrier:
    """b_D(q, qd) = -1/2 qd^T M(q) qd + alpha_e b(q)  (eq. 49), relative degree one.

    Pairs the position barrier b (a relative-degree-two :class:`HOCBF` on an
    :class:`EulerLagrangeSystem`, whose row stays in the QP, eq. 55) with the feasibility
    constraint derived from b_D: eq. (18) applied to b_D by default, or eq. (54) as
    printed with ``form=FeasibilityForm.EQ54`` (PAPER-NOTES item 2).

    For ``M q'' + C q' + G + D = B u`` with M' - 2C skew,

        L_f b_D = alpha_e L_f b + q'^T (G + D),    L_g b_D = -q'^T B,

    which is eq. (52) when G = D = 0 and B = I. Both are computed by automatic
    differentiation (the identity is tested, not assumed). Conditions, checked here:

    * M' - 2C skew-symmetric (checked at sample states; ModelParameterError otherwise):
      without it L_f b_D carries -1/2 q'^T (M' - 2C) q' and eq. (54) no longer means what
      the paper derives.
    * Full actuation, rank B(q) = n_dof (checked at sample states; ModelParameterError):
      otherwise some q' != 0 has q'^T B = 0, b_D's condition does not depend on u there
      and b_D is not a CBF (an underactuated cart-pole cannot use this barrier).
    * With gravity, the box must hold the arm still: u_g = B^+ G(q) inside the bounds
      wherever the arm may rest (at rest L_g b_D = 0 and the position row needs
      d b/dq M^{-1} (B u - G) >= 0). Pass ``bounds`` to check this at the sample states
      (a warning names the worst joint); it is not a theorem-level check.

    Args:
        barrier: HOCBF of b(q) (units m^2 for the arm's obstacles).
        alpha_e: the weight alpha_e > 0 of eq. (49) (J / m^2 for the arm), or a function
            of the barrier's runtime parameters ``p -> alpha_e`` (p: SX (n_params,), e.g.
            ``lambda p: p[3]``) so that one filter serves every weight; the value passed at
            run time must then be > 0 (b_D means eq. 49 only then; it is not checked).
        alpha: class-K function of b_D's own condition (eq. 53); Linear(1.0) by default,
            since the paper does not state it.
        form: which feasibility form to build.
        bounds: optional input box; if given, gravity compensation inside it is checked
            at ``rest_states`` (k, n_dof) joint positions, default the random samples.
        rest_states: where the arm may rest, for that check (e.g. its reference path).
        n_samples: random states (standard normal, seeded) for the structural checks.
        closed_form: build b_F from the closed forms above instead of differentiating b_D
            (valid because the conditions are checked; equal to round-off, and the QP (55)
            terms of a 7-DOF arm shrink from 41.6k to 15.5k SX instructions,
            docs/robots.md). Default False: automatic differentiation, as the paper's
            reading is tested against.
        b_F_from: ``"energy"`` (default, the paper's QP 55): b_F from b_D. ``"row"``: b_F
            from b's own HOCBF row, the row QP (55) holds (eq. 18 on it), so b_F > 0 means
            that row meets the box (Remark 6's step "K_D in K_S" is not needed; issue 14).
            Remark 2 then scales b's class-K terms.
        smooth_eps: None, or eps > 0 for the smooth box term of :mod:`hocbf.core.smooth_box`
            (units of the source row's coefficients: rad/s for b_D's row a = -B^T qd).
    """

    def __init__(
        self,
        barrier: HOCBF,
        alpha_e: float,
        alpha: Linear | Power | None = None,
        form: FeasibilityForm = FeasibilityForm.EQ18,
        bounds: InputBounds | None = None,
        n_samples: int = 8,
        rest_states: np.ndarray | None = None,
        closed_form: bool = False,
        b_F_from: str = "energy",
        smooth_eps: float | None = None,
    ) -> None:
        system = barrier.system
        if not isinstance(system, EulerLagrangeSystem):
            raise TypeError(
                f"EnergyBarrier needs a barrier on an EulerLagrangeSystem, got "
                f"{type(system).__name__} '{system.name}'"
            )
        tv, n_p = barrier.time_varying, barrier.n_params
        weight = _weight(alpha_e, n_p, barrier.name)
        samples = np.random.default_rng(1).standard_normal((n_samples, system.n_states))
        _check_structure(system, samples)
        self.barrier = barrier
        self.alpha_e = alpha_e if callable(alpha_e) else float(alpha_e)
        self.alpha = alpha if alpha is not None else Linear(1.0)
        qd, M = system.qd, system.M_expr
        kinetic = 0.5 * ca.mtimes([qd.T, M, qd])

        def h(*args: ca.SX) -> ca.SX:  # b_D in the energy barrier's own t, x, p symbols
            t = args[0] if tv else 0.0
            p = args[-1] if n_p else ca.SX(0, 1)
            return -kinetic + weight(p) * barrier.value_function(t, system.x, p)

        self.energy = HOCBF(
            system,
            h,
            [self.alpha],
            name=f"{barrier.name}_energy",
            n_params=n_p,
            time_varying=tv,
        )
        if b_F_from not in B_F_SOURCES:
            raise ValueError(f"b_F_from must be one of {B_F_SOURCES}, got {b_F_from!r}")
        self.b_F_from = b_F_from
        if b_F_from == "row":
            source = barrier
        else:
            source = (
                _closed_form(self.energy, barrier, weight(self.energy.p))
                if closed_form
                else self.energy
            )
        self.feasibility = FeasibilityConstraint(source, form, smooth_eps)  # type: ignore[arg-type]
        self.name = barrier.name
        if bounds is not None and system.has_gravity:
            qs = samples[:, : system.n_dof] if rest_states is None else rest_states
            margin, joint = self.gravity_compensation_margin(bounds, qs)
            if margin < 0:
                warnings.warn(
                    f"EnergyBarrier '{barrier.name}': holding the arm against gravity needs "
                    f"more than the bounds allow on input {joint} (short by {-margin:.3g} at "
                    "a sample state); QP (55) can be infeasible at rest near the boundary",
                    stacklevel=2,
                )

    def gravity_compensation_margin(self, bounds: InputBounds, qs: np.ndarray) -> tuple[float, int]:
        """Smallest distance of u_g = B^+ G(q) to the box (at t = 0) over q in qs (k, n_dof).

        Returns (margin, index of the input where it occurs).

        Negative: gravity compensation lies outside the box at some q. Units of u.
        """
        system = self.system
        lo, hi = bounds.at(0.0)
        worst, joint = np.inf, 0
        for q in np.atleast_2d(qs):
            ug = np.linalg.pinv(system.input_matrix(q)) @ system.gravity_force(q)
            m = np.minimum(hi - ug, ug - lo)
            if m.min() < worst:
                worst, joint = float(m.min()), int(np.argmin(m))
        return worst, joint

    @property
    def system(self) -> EulerLagrangeSystem:
        return self.barrier.system  # type: ignore[return-value]

    def value(self, x, t: float = 0.0, params=None) -> float:
        """b_D at the state x = [q, qd], time t [s] and the barrier's parameters."""
        return self.energy.value(x, t, params)

    def __repr__(self) -> str:
        return (
            f"EnergyBarrier({self.barrier.name!r}, alpha_e={self.alpha_e}, alpha={self.alpha}, "
            f"form={self.feasibility.form.value}{_options(self)})"
        )


def _weight(alpha_e, n_params: int, name: str):
    """alpha_e as a function of the parameter vector p (a constant or the given function)."""
    if callable(alpha_e):
        if not n_params:
            raise ValueError(
                f"EnergyBarrier '{name}': alpha_e given as a function of the parameters, but "
                "the barrier has none (n_params=0); pass a number"
            )
        return alpha_e
    if isinstance(alpha_e, bool) or not isinstance(alpha_e, (int, float, np.number)):
        raise TypeError(f"alpha_e must be a number > 0 or a function p -> alpha_e, got {alpha_e!r}")
    value = float(alpha_e)
    if not value > 0:
        raise ValueError(f"alpha_e must be > 0, got {alpha_e!r}")
    return lambda p: value


def _options(bar: EnergyBarrier) -> str:
    """The non-default issue-14 options, for the repr."""
    out = "" if bar.b_F_from == "energy" else f", b_F_from={bar.b_F_from!r}"
    eps = bar.feasibility.smooth_eps
    return out + ("" if eps is None else f", smooth_eps={eps:g}")


class _ClosedFormRow:
    """The b_D HOCBF with its row (a, c) replaced by the closed forms; all else delegated.

    ``c_open`` is c with b_D as the free symbol ``beta``, and ``lie`` differentiates an
    expression of (x, beta) by the chain rule with b_D's known derivatives: differentiating
    q'^T M(q) q' through the rigid-body terms was 60 % of QP (55)'s graph on a 7-DOF arm.
    """

    def __init__(self, energy: HOCBF, a_expr: ca.SX, c_open: ca.SX, beta: ca.SX,
                 Lf_bD: ca.SX) -> None:  # fmt: skip
        self._energy, self.a_expr, self.c_open, self.beta = energy, a_expr, c_open, beta
        self.c_expr = self.close(c_open)
        self._Lf_bD, self._Lg_bD = Lf_bD, a_expr.T  # L_g b_D = -q'^T B = a^T

    def close(self, expr: ca.SX) -> ca.SX:
        """``expr`` with beta replaced by b_D(x)."""
        return ca.substitute(expr, self.beta, self._energy.b_expr)

    def lie(self, expr: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(L_f, L_g (1, q)) of a scalar ``expr`` of (t, x, p, beta), closed in b_D."""
        d_beta = ca.jacobian(expr, self.beta)
        system = self._energy.system
        Lf = self._energy.lie_f(expr) + d_beta * self._Lf_bD
        Lg = system.lie_g(expr) + d_beta * self._Lg_bD
        return self.close(Lf), self.close(Lg)

    def __getattr__(self, name: str):
        return getattr(self._energy, name)


def _closed_form(energy: HOCBF, barrier: HOCBF, alpha_e: float | ca.SX) -> _ClosedFormRow:
    """a = L_g b_D^T = -B^T q', c = -(alpha_e L_f b + q'^T (G + D) + delta alpha(b_D))."""
    system: EulerLagrangeSystem = energy.system  # type: ignore[assignment]
    qd = system.qd
    # d/dt b along the drift (with d_t b when time-varying), in b_D's own t and p symbols:
    # the barrier's are other symbols, free in every Function of b_D's inputs
    Lf_b = ca.substitute(barrier.lie_f(barrier.b_expr), ca.vertcat(barrier.t, barrier.p),
                         ca.vertcat(energy.t, energy.p))  # fmt: skip
    Lf_bD = alpha_e * Lf_b + ca.dot(qd, system.G_expr + system.D_expr)
    a = -ca.mtimes(system.B_expr.T, qd)
    beta = ca.SX.sym(f"{energy.name}_b_D")
    c_open = -(Lf_bD + energy.delta[0] * energy.alphas[0](beta))
    return _ClosedFormRow(energy, a, c_open, beta, Lf_bD)


def _check_structure(system: EulerLagrangeSystem, samples: np.ndarray) -> None:
    """The energy barrier's conditions: M' - 2C skew and rank B = n_dof at the samples."""
    defect = system.skew_defect(samples)
    if defect > _SKEW_TOL:
        raise ModelParameterError(
            f"EnergyBarrier needs M' - 2C skew-symmetric on system '{system.name}', but "
            f"(M' - 2C) + (M' - 2C)^T reaches {defect:.3g} (relative) at a sample state; "
            "pass coriolis=None to derive C from Christoffel symbols"
        )
    rank = system.actuation_rank(samples)
    if rank < system.n_dof:
        raise ModelParameterError(
            f"EnergyBarrier needs full actuation (rank B(q) = n_dof = {system.n_dof}) on "
            f"system '{system.name}', got rank {rank}: some joint velocities cannot be "
            "braked, so b_D is not a control barrier function there"
        )
