"""EulerLagrangeSystem: gravity, damping, an input matrix, underactuation, the LDL solve."""

import casadi as ca
import numpy as np
import pytest

from hocbf import EulerLagrangeSystem
from hocbf.core.euler_lagrange import ldl_solve
from hocbf.errors import DimensionError
from hocbf.models import PlanarArm3


def cart_pole(mc=1.0, mp=0.3, ell=0.5, grav=9.81, **options):
    """q = [cart position (m), pole angle from upright (rad)]; u = cart force (N)."""

    def mass(q):
        c = ca.cos(q[1])
        return ca.vertcat(ca.horzcat(mc + mp, mp * ell * c), ca.horzcat(mp * ell * c, mp * ell**2))

    def potential(q):
        return mp * grav * ell * ca.cos(q[1])

    return EulerLagrangeSystem(
        mass,
        None,
        2,
        "cart_pole",
        potential=potential,
        input_matrix=np.array([[1.0], [0.0]]),
        **options,
    )


def test_cart_pole_matches_its_textbook_equations():
    mc, mp, ell, grav = 1.0, 0.3, 0.5, 9.81
    system = cart_pole(mc, mp, ell, grav)
    assert system.n_controls == 1
    x, u = np.array([0.2, 0.4, -0.5, 1.3]), np.array([2.0])
    th, thd = x[1], x[3]
    # (mc + mp) xdd + mp l c thdd - mp l s thd^2 = u ;  mp l c xdd + mp l^2 thdd - mp g l s = 0
    A = np.array([[mc + mp, mp * ell * np.cos(th)], [mp * ell * np.cos(th), mp * ell**2]])
    rhs = np.array([u[0] + mp * ell * np.sin(th) * thd**2, mp * grav * ell * np.sin(th)])
    np.testing.assert_allclose(system.dynamics(x, u)[2:], np.linalg.solve(A, rhs), rtol=1e-12)


def test_dynamics_solve_the_full_equation_of_motion():
    B = np.array([[1.0, 0.5], [0.0, 2.0], [0.3, -1.0]])
    system = EulerLagrangeSystem(
        PlanarArm3().mass_expr,
        PlanarArm3().coriolis_expr,
        3,
        "arm_g",
        gravity=lambda q: ca.vertcat(ca.sin(q[0]), 2 * ca.cos(q[1]), q[2]),
        input_matrix=lambda q: B * (1 + 0 * q[0]),
        damping=lambda q, qd: 0.3 * qd,
    )
    x, u = np.array([0.1, -0.7, 0.4, 0.9, -0.2, 0.6]), np.array([1.5, -0.8])
    q, qd = x[:3], x[3:]
    M, C = system.mass(q), system.coriolis(q, qd)
    G = np.array([np.sin(q[0]), 2 * np.cos(q[1]), q[2]])
    expected = np.linalg.solve(M, B @ u - C @ qd - G - 0.3 * qd)
    np.testing.assert_allclose(system.dynamics(x, u), np.r_[qd, expected], rtol=1e-12)
    np.testing.assert_allclose(system.gravity_force(q), G, rtol=1e-14)


def test_potential_gives_its_gradient_as_gravity():
    system = cart_pole()
    q = np.array([0.0, 0.7])
    np.testing.assert_allclose(system.gravity_force(q), [0.0, -0.3 * 9.81 * 0.5 * np.sin(0.7)])


def test_ldl_solve_equals_a_dense_solve():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((6, 6))
    M = A @ A.T + 6 * np.eye(6)
    rhs = rng.standard_normal((6, 4))
    X = ca.Function("s", [], [ldl_solve(ca.SX(M), ca.SX(rhs))])()["o0"]
    np.testing.assert_allclose(np.asarray(X), np.linalg.solve(M, rhs), rtol=1e-12)


def test_planar_arm_graph_is_smaller_than_with_an_explicit_inverse():
    arm = PlanarArm3()
    system = arm.system
    fg = ca.Function("fg", [system.x], [system.f_expr, system.g_expr])
    q, qd = system.q, system.qd
    Minv = ca.inv(arm.mass_expr(q))
    f_inv = ca.vertcat(qd, -Minv @ arm.coriolis_expr(q, qd) @ qd)
    fg_inv = ca.Function("fg_inv", [system.x], [f_inv, ca.vertcat(ca.SX.zeros(3, 3), Minv)])
    assert fg.n_instructions() < fg_inv.n_instructions()
    x = np.array([0.3, -0.2, 0.4, 0.5, -0.3, 0.7])
    for a, b in zip(fg(x), fg_inv(x), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"gravity": lambda q: ca.vertcat(q[0], q[1])}, "G\\(q\\)"),
        ({"input_matrix": np.ones((2, 3))}, "B\\(q\\)"),
        ({"damping": lambda q, qd: qd[:2]}, "D\\(q, qd\\)"),
    ],
)
def test_wrong_shapes_are_named(kwargs, match):
    with pytest.raises(DimensionError, match=match):
        EulerLagrangeSystem(lambda q: ca.SX.eye(3), None, 3, **kwargs)


def test_gravity_and_potential_together_are_refused():
    with pytest.raises(ValueError, match="not both"):
        EulerLagrangeSystem(
            lambda q: ca.SX.eye(1), None, 1, gravity=lambda q: q, potential=lambda q: q**2
        )


def test_from_kinetic_energy_passes_gravity_on():
    system = EulerLagrangeSystem.from_kinetic_energy(
        lambda q, qd: 0.5 * 2.0 * qd[0] ** 2, 1, potential=lambda q: 9.81 * 2.0 * q[0]
    )
    np.testing.assert_allclose(system.dynamics([0.0, 0.0], [0.0]), [0.0, -9.81])


def test_lie_g_is_one_solve_equal_to_the_product_with_g():
    # L_g h = (dh/dq') M^-1 B, by one solve: equal to grad h @ g (NumPy solve as the oracle)
    # and smaller than that product, which carries all n_u columns of M^-1 B
    system = cart_pole(compact_lie=True)
    x = system.x
    h = ca.sin(x[0]) * x[2] + x[1] * x[3] ** 2
    fn = ca.Function("lg", [x], [system.lie_g(h)], {"cse": True})
    product = ca.Function("gh", [x], [ca.mtimes(ca.jacobian(h, x), system.g_expr)], {"cse": True})

    def mass(q):  # A(q) A(q)^T + I: symmetric positive definite
        A = ca.vertcat(*[ca.horzcat(*[ca.sin(q[j] + i) for j in range(3)]) for i in range(3)])
        return ca.mtimes(A, A.T) + ca.SX.eye(3)

    arm = EulerLagrangeSystem(mass, None, 3, "arm", compact_lie=True)
    z = arm.x
    h3 = ca.sin(z[0] + z[1]) * z[3] + z[4] * z[5]
    full = ca.Function("p", [z], [ca.mtimes(ca.jacobian(h3, z), arm.g_expr)], {"cse": True})
    assert ca.Function("s", [z], [arm.lie_g(h3)], {"cse": True}).n_instructions() < (
        full.n_instructions()
    )
    rng = np.random.default_rng(4)
    for _ in range(5):
        s = rng.uniform(-1, 1, 4)
        M, B = system.mass(s[:2]), system.input_matrix(s[:2])
        dh_dqd = np.array([np.sin(s[0]), 2 * s[1] * s[3]])
        want = np.linalg.solve(M, dh_dqd) @ B
        np.testing.assert_allclose(np.asarray(fn(s)).reshape(-1), want, rtol=1e-12)
        np.testing.assert_allclose(np.asarray(product(s)).reshape(-1), want, rtol=1e-12)
    assert system.lie_g(ca.cos(x[0])).nnz() == 0  # a function of q alone: structurally zero


def test_compact_lie_f_is_the_directional_derivative_along_f():
    # one forward sweep along f: equal to the gradient times f (central differences of the
    # expression along the drift as the oracle) for a scalar and a column expression
    system = cart_pole(compact_lie=True)
    x = system.x
    exprs = ca.vertcat(ca.sin(x[0]) * x[2] + x[1] * x[3] ** 2, ca.cos(x[1]) * x[3])
    fn = ca.Function("lf", [x], [system.lie_f(exprs)])
    value = ca.Function("h", [x], [exprs])
    rng = np.random.default_rng(8)
    for _ in range(5):
        s = rng.uniform(-1, 1, 4)
        step = 1e-6 * system.f(s)
        want = (np.asarray(value(s + step)) - np.asarray(value(s - step))).reshape(-1) / 2e-6
        np.testing.assert_allclose(np.asarray(fn(s)).reshape(-1), want, rtol=1e-7, atol=1e-8)
    plain = cart_pole()
    assert plain.compact_lie is False and system.compact_lie is True
