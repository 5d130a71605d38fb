"""High-order control barrier functions of any relative degree (paper eqs. 7-11)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.class_k import Linear, Power
from hocbf.core.symbolic import as_vector, is_structurally_zero, to_sx
from hocbf.core.system import ControlAffineSystem
from hocbf.errors import DimensionError, RelativeDegreeError

# A Lie derivative that is structurally non-zero but below this at every sample state is
# taken as zero (e.g. sin^2 + cos^2 - 1 terms CasADi does not simplify).
_NUMERIC_ZERO = 1e-10


class HOCBF:
    """A high-order control barrier function b(x) >= 0 of relative degree m.

    The chain psi_0 = b, psi_i = d/dt psi_{i-1} + delta_i alpha_i(psi_{i-1}) (eq. 7, with
    the Remark 2 scalings delta_i = 1 unless a filter says otherwise) gives the HOCBF
    condition (eq. 9) as one linear row in u:

        a(x) @ u >= c(x),   a = L_g L_f^{m-1} b,
                            c = -(L_f^m b + S(b) + delta_m alpha_m(psi_{m-1})).

    Args:
        system: the :class:`ControlAffineSystem` b is written for.
        h: callable x -> scalar CasADi expression b(x), x the system's SX column (n, 1).
        alphas: m class-K functions alpha_1..alpha_m; m must equal the relative degree,
            which is detected here (structurally, and numerically at sample states).
        name: used in messages and diagnostics.
        n_samples: random states (standard normal, seeded) used for the numeric check.

    Attributes:
        relative_degree: m.
        b_expr, psi_exprs, a_expr (q, 1), c_expr: symbolic quantities in ``system.x``
            and ``delta`` (the (m, 1) SX of Remark 2 scalings).
        Lf_m_b_expr, S_expr: L_f^m b and S(b) of eq. (10), for diagnostics and tests.
    """

    def __init__(
        self,
        system: ControlAffineSystem,
        h: Callable[[ca.SX], Any],
        alphas: Sequence[Linear | Power],
        name: str = "barrier",
        n_samples: int = 16,
    ) -> None:
        self.system = system
        self.name = name
        x = system.x
        b = to_sx(h(x), f"barrier '{name}' h(x)")
        if b.shape != (1, 1):
            raise DimensionError(f"barrier '{name}': h(x) must be a scalar, got shape {b.shape}")
        self.b_expr = b
        samples = np.random.default_rng(0).standard_normal((n_samples, system.n_states))
        lie_chain, m = _relative_degree(system, b, samples, name)
        self.relative_degree = m
        alphas = list(alphas)
        if len(alphas) != m:
            raise RelativeDegreeError(
                f"barrier '{name}' has relative degree {m} with respect to system "
                f"'{system.name}', so it needs {m} class-K function(s) in alphas; "
                f"got {len(alphas)}"
            )
        for i, alpha in enumerate(alphas):
            if not callable(alpha):
                raise TypeError(f"alphas[{i}] must be a class-K function, got {alpha!r}")
        self.alphas = tuple(alphas)

        self.delta = ca.SX.sym("delta", m)
        psi = [b]
        for i in range(1, m):
            psi.append(system.lie_f(psi[-1]) + self.delta[i - 1] * alphas[i - 1](psi[-1]))
        self.psi_exprs = psi
        self.Lf_m_b_expr = system.lie_f(lie_chain[-1])
        Lf_psi = system.lie_f(psi[-1])
        self.S_expr = Lf_psi - self.Lf_m_b_expr
        self.a_expr = system.lie_g(lie_chain[-1]).T
        self.c_expr = -(Lf_psi + self.delta[m - 1] * alphas[m - 1](psi[-1]))

        args = [x, self.delta]
        self._psi_fn = ca.Function(f"{name}_psi", args, [ca.vertcat(*psi)])
        self._constraint_fn = ca.Function(f"{name}_constraint", args, [self.a_expr, self.c_expr])
        self._ones = np.ones(m)

    # -- numeric ------------------------------------------------------------------
    def value(self, x: Any) -> float:
        """b(x) at a state (n,)."""
        return float(self.psi(x)[0])

    def psi(self, x: Any, delta: Any = None) -> np.ndarray:
        """[psi_0, ..., psi_{m-1}] at x (n,); shape (m,)."""
        xv = as_vector(x, self.system.n_states, "x")
        d = self._ones if delta is None else as_vector(delta, self.relative_degree, "delta")
        return np.asarray(self._psi_fn(xv, d), dtype=float).reshape(-1)

    def constraint(self, x: Any, delta: Any = None) -> tuple[np.ndarray, float]:
        """The HOCBF condition at x (n,) as ``a @ u >= c``: returns a (q,) and c (float)."""
        xv = as_vector(x, self.system.n_states, "x")
        d = self._ones if delta is None else as_vector(delta, self.relative_degree, "delta")
        a, c = self._constraint_fn(xv, d)
        return np.asarray(a, dtype=float).reshape(-1), float(c)

    @property
    def psi_function(self) -> ca.Function:
        """CasADi Function (x, delta) -> psi (m, 1); ``.map(N)`` evaluates N states at once."""
        return self._psi_fn

    @property
    def constraint_function(self) -> ca.Function:
        """CasADi Function (x, delta) -> (a (q, 1), c): for compiled pipelines."""
        return self._constraint_fn

    def __repr__(self) -> str:
        return (
            f"HOCBF(name={self.name!r}, system={self.system.name!r}, "
            f"relative_degree={self.relative_degree}, alphas={list(self.alphas)})"
        )


def _relative_degree(
    system: ControlAffineSystem, b: ca.SX, samples: np.ndarray, name: str
) -> tuple[list[ca.SX], int]:
    """[b, L_f b, ..., L_f^{m-1} b] and m: the first k with L_g L_f^{k-1} b != 0."""
    chain = [b]
    for k in range(1, system.n_states + 1):
        Lg = system.lie_g(chain[-1])
        if not is_structurally_zero(Lg) and not _numerically_zero(system.x, Lg, samples):
            return chain, k
        chain.append(system.lie_f(chain[-1]))
    raise RelativeDegreeError(
        f"barrier '{name}': the input never appears in the first {system.n_states} "
        f"time derivatives of h along system '{system.name}' (no relative degree <= n)"
    )


def _numerically_zero(x: ca.SX, expr: ca.SX, samples: np.ndarray) -> bool:
    fn = ca.Function("lie_sample", [x], [expr])
    values = np.array([np.asarray(fn(s), dtype=float).reshape(-1) for s in samples])
    finite = values[np.isfinite(values).all(axis=1)]
    if finite.size == 0:  # the expression cannot be evaluated at the samples: trust structure
        return False
    return bool(np.max(np.abs(finite)) < _NUMERIC_ZERO)
