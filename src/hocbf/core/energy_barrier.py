"""The energy-based barrier of Euler-Lagrange systems (paper Definition 9, eqs. 49-54)."""

from __future__ import annotations

import casadi as ca

from hocbf.core.barrier import HOCBF
from hocbf.core.class_k import Linear, Power
from hocbf.core.euler_lagrange import EulerLagrangeSystem
from hocbf.core.feasibility import FeasibilityConstraint, FeasibilityForm


class EnergyBarrier:
    """b_D(q, qd) = -1/2 qd^T M(q) qd + alpha_e b(q)  (eq. 49), relative degree one.

    Pairs the position barrier b (a relative-degree-two :class:`HOCBF` on an
    :class:`EulerLagrangeSystem`, whose row stays in the QP, eq. 55) with the feasibility
    constraint derived from b_D: eq. (18) applied to b_D by default, or eq. (54) as
    printed with ``form=FeasibilityForm.EQ54`` (PAPER-NOTES item 2).

    By M' - 2C skew, L_f b_D = alpha_e L_f b and L_g b_D = -qd^T (eq. 52); here both are
    computed by automatic differentiation and the identity is tested, not assumed.

    Args:
        barrier: HOCBF of b(q) (units m^2 for the arm's obstacles).
        alpha_e: the weight alpha_e > 0 of eq. (49) (J / m^2 for the arm).
        alpha: class-K function of b_D's own condition (eq. 53); Linear(1.0) by default,
            since the paper does not state it.
        form: which feasibility form to build.
    """

    def __init__(
        self,
        barrier: HOCBF,
        alpha_e: float,
        alpha: Linear | Power | None = None,
        form: FeasibilityForm = FeasibilityForm.EQ18,
    ) -> None:
        system = barrier.system
        if not isinstance(system, EulerLagrangeSystem):
            raise TypeError(
                f"EnergyBarrier needs a barrier on an EulerLagrangeSystem, got "
                f"{type(system).__name__} '{system.name}'"
            )
        alpha_e = float(alpha_e)
        if not alpha_e > 0:
            raise ValueError(f"alpha_e must be > 0, got {alpha_e!r}")
        self.barrier = barrier
        self.alpha_e = alpha_e
        self.alpha = alpha if alpha is not None else Linear(1.0)
        qd, M = system.qd, system.M_expr
        kinetic = 0.5 * ca.mtimes([qd.T, M, qd])
        tv, n_p = barrier.time_varying, barrier.n_params

        def h(*args: ca.SX) -> ca.SX:  # b_D in the energy barrier's own t, x, p symbols
            t = args[0] if tv else 0.0
            p = args[-1] if n_p else ca.SX(0, 1)
            return -kinetic + alpha_e * barrier.value_function(t, system.x, p)

        self.energy = HOCBF(
            system,
            h,
            [self.alpha],
            name=f"{barrier.name}_energy",
            n_params=n_p,
            time_varying=tv,
        )
        self.feasibility = FeasibilityConstraint(self.energy, form)
        self.name = barrier.name

    @property
    def system(self) -> EulerLagrangeSystem:
        return self.barrier.system  # type: ignore[return-value]

    def value(self, x) -> float:
        """b_D at the state x = [q, qd]."""
        return self.energy.value(x)

    def __repr__(self) -> str:
        return (
            f"EnergyBarrier({self.barrier.name!r}, alpha_e={self.alpha_e}, alpha={self.alpha}, "
            f"form={self.feasibility.form.value})"
        )
