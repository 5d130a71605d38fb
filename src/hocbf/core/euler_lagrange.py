"""Euler-Lagrange systems  M(q) q'' + C(q, q') q' = u  as control-affine systems."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.symbolic import as_vector, check_shape, to_sx
from hocbf.core.system import ControlAffineSystem
from hocbf.errors import DimensionError


def christoffel_coriolis(M: ca.SX, q: ca.SX, qd: ca.SX) -> ca.SX:
    """C(q, q') from the Christoffel symbols of M(q), the form in which M' - 2C is skew.

    C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) qd_i.
    """
    n = q.numel()
    dM = [ca.jacobian(M[:, j], q) for j in range(n)]  # dM[j][k, i] = dM_kj / dq_i
    C = ca.SX.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = sum(0.5 * (dM[j][k, i] + dM[i][k, j] - dM[j][i, k]) * qd[i] for i in range(n))
    return C


class EulerLagrangeSystem(ControlAffineSystem):
    """A fully actuated mechanical system ``M(q) q'' + C(q, q') q' = u``, state x = [q, q'].

    As a control-affine system: f(x) = [q'; -M^{-1} C q'], g(x) = [0; M^{-1}].
    q in rad (or m), q' in rad/s, u in N m (or N): the units of M and C decide.

    Args:
        mass: callable q -> M(q), an (n_dof, n_dof) symmetric positive definite SX matrix.
        coriolis: callable (q, q') -> C(q, q') (n_dof, n_dof); if None, C is derived from
            M by Christoffel symbols (then M' - 2C is skew by construction).
        n_dof: number of generalised coordinates.
        name: used in messages.
    """

    def __init__(
        self,
        mass: Callable[[ca.SX], Any],
        coriolis: Callable[[ca.SX, ca.SX], Any] | None,
        n_dof: int,
        name: str = "euler_lagrange",
    ) -> None:
        if int(n_dof) != n_dof or n_dof < 1:
            raise DimensionError(f"n_dof must be a positive integer, got {n_dof!r}")
        n = int(n_dof)
        self.n_dof = n
        q = ca.SX.sym("q", n)
        qd = ca.SX.sym("qd", n)
        M = check_shape(to_sx(mass(q), "M(q)"), (n, n), "M(q)")
        if coriolis is None:
            C = christoffel_coriolis(M, q, qd)
        else:
            C = check_shape(to_sx(coriolis(q, qd), "C(q, qd)"), (n, n), "C(q, qd)")
        self._mass = ca.Function(f"{name}_M", [q], [M])
        self._coriolis = ca.Function(f"{name}_C", [q, qd], [C])
        Minv = ca.inv(M)

        def f(x: ca.SX) -> ca.SX:
            qx, qdx = x[:n], x[n:]
            Cx = self._coriolis(qx, qdx)
            Minvx = ca.substitute(Minv, q, qx)
            return ca.vertcat(qdx, -ca.mtimes(Minvx, ca.mtimes(Cx, qdx)))

        def g(x: ca.SX) -> ca.SX:
            return ca.vertcat(ca.SX.zeros(n, n), ca.substitute(Minv, q, x[:n]))

        super().__init__(f, g, n_states=2 * n, n_controls=n, name=name)
        self.q = self.x[:n]
        self.qd = self.x[n:]
        self.M_expr = self._mass(self.q)
        self.C_expr = self._coriolis(self.q, self.qd)

    @classmethod
    def from_kinetic_energy(
        cls, kinetic_energy: Callable[[ca.SX, ca.SX], Any], n_dof: int, name: str = "euler_lagrange"
    ) -> EulerLagrangeSystem:
        """Build the system from T(q, q') = 1/2 q'^T M(q) q': M is the Hessian of T in q'."""
        q = ca.SX.sym("q", n_dof)
        qd = ca.SX.sym("qd", n_dof)
        T = to_sx(kinetic_energy(q, qd), "T(q, qd)")
        if T.shape != (1, 1):
            raise DimensionError(f"T(q, qd) must be a scalar, got shape {T.shape}")
        M = ca.hessian(T, qd)[0]
        M_of_q = ca.Function(f"{name}_M_from_T", [q], [ca.substitute(M, qd, ca.DM.zeros(n_dof))])
        return cls(lambda qq: M_of_q(qq), None, n_dof, name)

    def mass(self, q: Any) -> np.ndarray:
        """M(q), shape (n_dof, n_dof)."""
        return np.asarray(self._mass(as_vector(q, self.n_dof, "q")), dtype=float)

    def coriolis(self, q: Any, qd: Any) -> np.ndarray:
        """C(q, q'), shape (n_dof, n_dof)."""
        out = self._coriolis(as_vector(q, self.n_dof, "q"), as_vector(qd, self.n_dof, "qd"))
        return np.asarray(out, dtype=float)

    def kinetic_energy(self, x: Any) -> float:
        """1/2 q'^T M(q) q' at the state x = [q, q'] (2 n_dof,)."""
        xv = as_vector(x, self.n_states, "x")
        q, qd = xv[: self.n_dof], xv[self.n_dof :]
        return float(0.5 * qd @ self.mass(q) @ qd)
