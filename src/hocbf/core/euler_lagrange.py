"""Euler-Lagrange systems  M(q) q'' + C(q, q') q' + G(q) + D(q, q') = B(q) u  (control-affine).

With x = [q, q'] the system is x' = f(x) + g(x) u,

    f(x) = [q'; -M^{-1} (C q' + G + D)],    g(x) = [0; M^{-1} B].

M^{-1} is never formed: one symbolic LDL^T factorisation of M (M is symmetric positive
definite) solves for the drift and every column of B at once, so the factor's nodes are
shared between f and g (:func:`ldl_solve`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.symbolic import as_vector, check_shape, is_structurally_zero, to_sx
from hocbf.core.system import ControlAffineSystem
from hocbf.errors import DimensionError, ModelParameterError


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


def ldl_solve(M: ca.SX, rhs: ca.SX) -> ca.SX:
    """X with M X = rhs for a symmetric positive definite (n, n) SX matrix M, rhs (n, k).

    Symbolic LDL^T without pivoting (valid for positive definite M); only the lower
    triangle of M is read. Structural zeros of M (e.g. a chain's decoupled joints) stay
    zero in the factor, which keeps the graph smaller than a cofactor inverse.
    """
    n = M.shape[0]
    L: list[list[Any]] = [[None] * n for _ in range(n)]
    d: list[Any] = [None] * n
    for j in range(n):
        d[j] = M[j, j] - sum((L[j][k] ** 2 * d[k] for k in range(j)), ca.SX(0))
        for i in range(j + 1, n):
            s = M[i, j] - sum((L[i][k] * L[j][k] * d[k] for k in range(j)), ca.SX(0))
            L[i][j] = s / d[j]
    cols = []
    for c in range(rhs.shape[1]):
        y: list[Any] = [None] * n
        for i in range(n):  # L y = b
            y[i] = rhs[i, c] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))
        z = [y[i] / d[i] for i in range(n)]
        xs: list[Any] = [None] * n
        for i in reversed(range(n)):  # L^T x = z
            xs[i] = z[i] - sum((L[k][i] * xs[k] for k in range(i + 1, n)), ca.SX(0))
        cols.append(ca.vertcat(*xs))
    return ca.horzcat(*cols)


def _vector(value: Any, n: int, what: str) -> ca.SX:
    expr = to_sx(value, what)
    if expr.shape == (1, n) and n > 1:
        expr = expr.T
    return check_shape(expr, (n, 1), what)


def _check_equal(diff: ca.Function, n: int, name: str) -> None:
    """coriolis_force must equal C q' (relative 1e-9 at seeded sample states)."""
    rng = np.random.default_rng(2)
    for _ in range(4):
        d, ref = (np.asarray(v, dtype=float) for v in diff(*rng.standard_normal((2, n))))
        if np.max(np.abs(d)) > 1e-9 * max(1.0, np.max(np.abs(ref))):
            raise ModelParameterError(
                f"{name}: coriolis_force(q, qd) differs from C(q, qd) qd by "
                f"{np.max(np.abs(d)):.3g}; they must describe the same forces"
            )


class EulerLagrangeSystem(ControlAffineSystem):
    """A mechanical system ``M q'' + C q' + G + D = B u`` with state x = [q, q'] (2 n_dof,).

    q in rad (or m), q' in rad/s, u in N m (or N): the units of M, C, G, B decide.

    Args:
        mass: callable q -> M(q), an (n_dof, n_dof) symmetric positive definite matrix.
        coriolis: callable (q, q') -> C(q, q') (n_dof, n_dof); if None, C is derived from
            M by Christoffel symbols (then M' - 2C is skew by construction).
        n_dof: number of generalised coordinates.
        name: used in messages.
        gravity: callable q -> G(q) (n_dof,), the generalised gravity force (N m); None: 0.
        input_matrix: callable q -> B(q) (n_dof, n_u), or a constant (n_dof, n_u) array;
            None: the identity (fully actuated, n_u = n_dof). n_u < n_dof is underactuated.
        damping: callable (q, q') -> D(q, q') (n_dof,), the dissipative force (already
            multiplied by q', e.g. D = diag(c) q'); None: 0.
        potential: callable q -> V(q) (scalar, J); then G = dV/dq. Not with ``gravity``.
        coriolis_force: callable (q, q') -> C(q, q') q' (n_dof,), used in the drift instead
            of the product C q' when it is cheaper (e.g. a recursive Newton-Euler term);
            it must equal C q' (checked at sample states, ModelParameterError otherwise).
        compact_lie: Lie derivatives in fewer operations, equal to round-off (the
            manipulators use it): L_f by one forward sweep along f instead of the gradient
            times f, and L_g by one solve with M's factor instead of the product with
            g = [0; M^{-1} B] (:meth:`lie_g`).

    Attributes:
        q, qd: the halves of ``x``; M_expr, C_expr, G_expr (n, 1), D_expr (n, 1),
        B_expr (n, n_u): symbolic in ``x``.
    """

    def __init__(
        self,
        mass: Callable[[ca.SX], Any],
        coriolis: Callable[[ca.SX, ca.SX], Any] | None,
        n_dof: int,
        name: str = "euler_lagrange",
        gravity: Callable[[ca.SX], Any] | None = None,
        input_matrix: Callable[[ca.SX], Any] | Any = None,
        damping: Callable[[ca.SX, ca.SX], Any] | None = None,
        potential: Callable[[ca.SX], Any] | None = None,
        coriolis_force: Callable[[ca.SX, ca.SX], Any] | None = None,
        compact_lie: bool = False,
    ) -> None:
        if isinstance(n_dof, bool) or int(n_dof) != n_dof or n_dof < 1:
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
        if gravity is not None and potential is not None:
            raise ValueError("give either gravity (q -> G(q)) or potential (q -> V(q)), not both")
        if potential is not None:
            V = to_sx(potential(q), "V(q)")
            if V.shape != (1, 1):
                raise DimensionError(f"V(q) must be a scalar, got shape {V.shape}")
            G = ca.gradient(V, q)
        elif gravity is not None:
            G = _vector(gravity(q), n, "G(q)")
        else:
            G = ca.SX.zeros(n, 1)
        D = ca.SX.zeros(n, 1) if damping is None else _vector(damping(q, qd), n, "D(q, qd)")
        if input_matrix is None:
            B = ca.SX.eye(n)
        else:
            raw = input_matrix(q) if callable(input_matrix) else input_matrix
            B = to_sx(raw, "B(q)")
            if B.shape[0] != n and B.shape == (1, n):
                B = B.T
            if B.shape[0] != n or B.shape[1] < 1:
                raise DimensionError(
                    f"B(q) must have shape (n_dof, n_u) = ({n}, n_u) with n_u >= 1, got {B.shape}"
                )
        n_u = B.shape[1]
        Cqd = ca.mtimes(C, qd)
        if coriolis_force is not None:
            given = _vector(coriolis_force(q, qd), n, "C(q, qd) qd")
            _check_equal(ca.Function("c", [q, qd], [given - Cqd, Cqd]), n, name)
            Cqd = given
        # One factorisation of M for the drift and all columns of B.
        sol = ldl_solve(M, ca.horzcat(-(Cqd + G + D), B))
        self._parts = ca.Function(f"{name}_el", [q, qd], [M, C, G, D, B, sol[:, 0], sol[:, 1:]])
        cache: dict[str, Any] = {}

        def f(x: ca.SX) -> ca.SX:
            cache["out"] = self._parts(x[:n], x[n:])
            return ca.vertcat(x[n:], cache["out"][5])

        def g(x: ca.SX) -> ca.SX:
            return ca.vertcat(ca.SX.zeros(n, n_u), cache["out"][6])

        super().__init__(f, g, n_states=2 * n, n_controls=n_u, name=name)
        self.q = self.x[:n]
        self.qd = self.x[n:]
        self.M_expr, self.C_expr, self.G_expr, self.D_expr, self.B_expr = cache["out"][:5]
        self.compact_lie = bool(compact_lie)
        self.has_gravity = gravity is not None or potential is not None
        self.has_damping = damping is not None
        self._numeric = ca.Function(
            f"{name}_terms",
            [self.x],
            [self.M_expr, self.C_expr, self.G_expr, self.D_expr, self.B_expr],
        )

    def lie_f(self, expr: ca.SX) -> ca.SX:
        """L_f of a scalar or column expression; with ``compact_lie`` one forward sweep
        along f (a directional derivative), else the Jacobian times f."""
        if not self.compact_lie or expr.shape[1] != 1:  # a row keeps the generic shape
            return super().lie_f(expr)
        return ca.jtimes(expr, self.x, self.f_expr)

    def lie_g(self, expr: ca.SX) -> ca.SX:
        """L_g of a scalar expression: (d expr / dq') M^{-1} B, shape (1, n_u).

        With ``compact_lie``: one solve with M's LDL^T factor (its nodes are those of f and
        g, merged by the step's cse) instead of the product with all n_u columns of
        M^{-1} B (a 7-DOF arm's QP (55) step: 5 % fewer instructions).
        """
        if not self.compact_lie:
            return super().lie_g(expr)
        n = self.n_dof
        grad = ca.jacobian(expr, self.x)[:, n:]
        if is_structurally_zero(grad):
            return ca.SX(1, self.n_controls)
        return ca.mtimes(ldl_solve(self.M_expr, grad.T).T, self.B_expr)

    @classmethod
    def from_kinetic_energy(
        cls,
        kinetic_energy: Callable[[ca.SX, ca.SX], Any],
        n_dof: int,
        name: str = "euler_lagrange",
        **terms: Any,
    ) -> EulerLagrangeSystem:
        """Build the system from T(q, q') = 1/2 q'^T M(q) q': M is the Hessian of T in q'.

        ``terms`` (gravity, input_matrix, damping, potential) are passed on unchanged.
        """
        q = ca.SX.sym("q", n_dof)
        qd = ca.SX.sym("qd", n_dof)
        T = to_sx(kinetic_energy(q, qd), "T(q, qd)")
        if T.shape != (1, 1):
            raise DimensionError(f"T(q, qd) must be a scalar, got shape {T.shape}")
        M = ca.hessian(T, qd)[0]
        M_of_q = ca.Function(f"{name}_M_from_T", [q], [ca.substitute(M, qd, ca.DM.zeros(n_dof))])
        return cls(lambda qq: M_of_q(qq), None, n_dof, name, **terms)

    # -- numeric ------------------------------------------------------------------
    def _terms(self, q: Any, qd: Any | None = None) -> list[np.ndarray]:
        qv = as_vector(q, self.n_dof, "q")
        qdv = np.zeros(self.n_dof) if qd is None else as_vector(qd, self.n_dof, "qd")
        return [np.asarray(t, dtype=float) for t in self._numeric(np.concatenate([qv, qdv]))]

    def mass(self, q: Any) -> np.ndarray:
        """M(q), shape (n_dof, n_dof)."""
        return self._terms(q)[0]

    def coriolis(self, q: Any, qd: Any) -> np.ndarray:
        """C(q, q'), shape (n_dof, n_dof)."""
        return self._terms(q, qd)[1]

    def gravity_force(self, q: Any) -> np.ndarray:
        """G(q), shape (n_dof,)."""
        return self._terms(q)[2].reshape(-1)

    def damping_force(self, q: Any, qd: Any) -> np.ndarray:
        """D(q, q'), shape (n_dof,)."""
        return self._terms(q, qd)[3].reshape(-1)

    def input_matrix(self, q: Any) -> np.ndarray:
        """B(q), shape (n_dof, n_u)."""
        return self._terms(q)[4].reshape(self.n_dof, self.n_controls)

    def kinetic_energy(self, x: Any) -> float:
        """1/2 q'^T M(q) q' at the state x = [q, q'] (2 n_dof,)."""
        xv = as_vector(x, self.n_states, "x")
        q, qd = xv[: self.n_dof], xv[self.n_dof :]
        return float(0.5 * qd @ self.mass(q) @ qd)

    # -- structural checks (used by the energy barrier) -----------------------------
    def skew_defect(self, states: np.ndarray) -> float:
        """max |(M' - 2C) + (M' - 2C)^T| over the given states (k, 2 n_dof): 0 when skew.

        M' = dM/dq q' is exact (automatic differentiation). Relative to max(1, |M'|).
        """
        n = self.n_dof
        Mdot = ca.jacobian(ca.vec(self.M_expr), self.q) @ self.qd
        N = ca.reshape(Mdot, n, n) - 2 * self.C_expr
        fn = ca.Function("skew", [self.x], [N + N.T, ca.reshape(Mdot, n, n)])
        worst = 0.0
        for s in np.atleast_2d(states):
            sym, md = (np.asarray(v, dtype=float) for v in fn(s))
            worst = max(worst, float(np.max(np.abs(sym))) / max(1.0, float(np.max(np.abs(md)))))
        return worst

    def actuation_rank(self, states: np.ndarray) -> int:
        """The smallest rank of B(q) over the given states (k, 2 n_dof)."""
        return min(
            int(np.linalg.matrix_rank(self.input_matrix(s[: self.n_dof])))
            for s in np.atleast_2d(states)
        )
