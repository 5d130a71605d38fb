"""Energy barrier: the identity of eq. (52) on a random Euler-Lagrange system, and (54)."""

import casadi as ca
import numpy as np
import pytest

from hocbf import HOCBF, EnergyBarrier, EulerLagrangeSystem, InputBounds, Linear
from hocbf.core.feasibility import FeasibilityForm

RNG = np.random.default_rng(7)
W = RNG.standard_normal((3, 3, 3))


def random_mass(q):
    # M(q) = A(q) A(q)^T + I with trigonometric entries: symmetric positive definite
    A = ca.SX.zeros(3, 3)
    for i in range(3):
        for j in range(3):
            A[i, j] = sum(W[i, j, k] * ca.sin(q[k] + i - j) for k in range(3))
    return ca.mtimes(A, A.T) + ca.SX.eye(3)


SYSTEM = EulerLagrangeSystem(random_mass, None, 3, "random_el")
POSITION = HOCBF(SYSTEM, lambda x: ca.sin(x[0]) + x[1] * x[2] - 0.3, [Linear(2.0), Linear(1.0)])
ENERGY = EnergyBarrier(POSITION, alpha_e=1.7)


def Lie_terms(barrier, x):
    sys = barrier.system
    fn = ca.Function("t", [sys.x], [sys.lie_f(barrier.b_expr), sys.lie_g(barrier.b_expr)])
    Lf, Lg = fn(x)
    return float(Lf), np.asarray(Lg).reshape(-1)


@pytest.mark.parametrize("seed", range(20))
def test_energy_lie_derivatives_reduce_to_eq52(seed):
    x = np.random.default_rng(seed).uniform(-2, 2, 6)
    Lf_bD, Lg_bD = Lie_terms(ENERGY.energy, x)
    Lf_b, _ = Lie_terms(POSITION, x)
    assert Lf_bD == pytest.approx(1.7 * Lf_b, rel=1e-9, abs=1e-9)
    np.testing.assert_allclose(Lg_bD, -x[3:], atol=1e-9)


def test_energy_barrier_value_matches_definition():
    x = np.array([0.3, -0.4, 0.9, 1.0, -2.0, 0.5])
    qd, M = x[3:], SYSTEM.mass(x[:3])
    assert ENERGY.value(x) == pytest.approx(-0.5 * qd @ M @ qd + 1.7 * POSITION.value(x))
    assert ENERGY.energy.relative_degree == 1


def b_F_of(barrier, x, lo, hi):
    import hocbf

    flt = hocbf.FeasibilityGuaranteedFilter(SYSTEM, barrier, InputBounds(lo, hi))
    return flt.b_F(0.0, x)


@pytest.mark.parametrize("form, sign", [(FeasibilityForm.EQ18, -1), (FeasibilityForm.EQ54, 1)])
def test_feasibility_forms_match_eq54_and_eq18(form, sign):
    x = np.array([0.3, -0.4, 0.9, 1.0, -2.0, 0.5])
    lo, hi = -np.array([5.0, 4.0, 3.0]), np.array([5.0, 4.0, 3.0])
    barrier = EnergyBarrier(POSITION, 1.7, Linear(1.0), form)
    Lf_b, _ = Lie_terms(POSITION, x)
    qd = x[3:]
    # eq. (54): alpha_e L_f b + alpha(b_D) + sum min(qd_i u_min_i, qd_i u_max_i); (18) flips
    expected = 1.7 * Lf_b + ENERGY.value(x) - sign * -np.minimum(qd * lo, qd * hi).sum()
    assert b_F_of(barrier, x, lo, hi) == pytest.approx(expected, rel=1e-9)


def test_energy_barrier_needs_euler_lagrange_system():
    from hocbf.models import disc_obstacle, double_integrator

    di = double_integrator(2)
    bar = HOCBF(di, disc_obstacle((0, 0), 1.0), [Linear(1.0), Linear(1.0)])
    with pytest.raises(TypeError, match="EulerLagrangeSystem"):
        EnergyBarrier(bar, 1.0)


# -- gravity, damping and an input matrix -------------------------------------------------
B_CONST = np.array([[1.0, 0.2, 0.0], [0.0, 0.8, -0.3], [0.1, 0.0, 1.5]])  # full rank


def potential(q):
    return 3.0 * ca.cos(q[0]) + 1.2 * ca.sin(q[0] + q[1]) + 0.4 * q[2] ** 2


def damping(q, qd):
    return ca.vertcat(0.5 * qd[0], 0.2 * qd[1] * (1 + q[0] ** 2), 0.9 * qd[2])


GRAVITY_SYSTEM = EulerLagrangeSystem(
    random_mass,
    None,
    3,
    "random_el_g",
    potential=potential,
    input_matrix=B_CONST,
    damping=damping,
)
G_POSITION = HOCBF(
    GRAVITY_SYSTEM, lambda x: ca.sin(x[0]) + x[1] * x[2] - 0.3, [Linear(2.0), Linear(1.0)]
)
G_ENERGY = EnergyBarrier(G_POSITION, alpha_e=1.7)


@pytest.mark.parametrize("seed", range(10))
def test_energy_lie_derivatives_with_gravity_damping_and_B(seed):
    # d/dt b_D = -q'^T B u + q'^T (G + D) + alpha_e L_f b when M' - 2C is skew
    x = np.random.default_rng(100 + seed).uniform(-2, 2, 6)
    q, qd = x[:3], x[3:]
    Lf_bD, Lg_bD = Lie_terms(G_ENERGY.energy, x)
    Lf_b, _ = Lie_terms(G_POSITION, x)
    G = GRAVITY_SYSTEM.gravity_force(q)
    D = GRAVITY_SYSTEM.damping_force(q, qd)
    np.testing.assert_allclose(Lg_bD, -qd @ B_CONST, rtol=1e-9, atol=1e-9)
    assert Lf_bD == pytest.approx(1.7 * Lf_b + qd @ (G + D), rel=1e-9, abs=1e-9)


def test_energy_barrier_refuses_a_coriolis_matrix_that_is_not_skew():
    from hocbf.core.euler_lagrange import christoffel_coriolis

    def bad_coriolis(q, qd):  # adds a symmetric part diag(qd) to M' - 2C
        return christoffel_coriolis(random_mass(q), q, qd) + ca.diag(qd)

    system = EulerLagrangeSystem(random_mass, bad_coriolis, 3, "not_skew")
    bar = HOCBF(system, lambda x: ca.sin(x[0]) - 0.3, [Linear(2.0), Linear(1.0)])
    with pytest.raises(ValueError, match="skew"):
        EnergyBarrier(bar, 1.0)


def test_energy_barrier_refuses_an_underactuated_system():
    system = EulerLagrangeSystem(random_mass, None, 3, "under", input_matrix=np.eye(3)[:, :2])
    bar = HOCBF(system, lambda x: ca.sin(x[0]) - 0.3, [Linear(2.0), Linear(1.0)])
    with pytest.raises(ValueError, match="full actuation"):
        EnergyBarrier(bar, 1.0)


def test_energy_barrier_warns_when_the_box_cannot_hold_gravity():
    # |dV/dq_0| = 3 |sin q_0| exceeds 0.1 at most sample states
    tight = InputBounds(-0.1 * np.ones(3), 0.1 * np.ones(3))
    with pytest.warns(UserWarning, match="gravity"):
        EnergyBarrier(G_POSITION, 1.7, bounds=tight)


def test_gravity_compensation_margin_is_the_distance_to_the_box():
    wide = InputBounds(-100 * np.ones(3), 100 * np.ones(3))
    q = np.array([0.4, -0.3, 0.8])
    ug = np.linalg.solve(B_CONST, GRAVITY_SYSTEM.gravity_force(q))
    margin, joint = G_ENERGY.gravity_compensation_margin(wide, q[None, :])
    assert margin == pytest.approx(100 - np.abs(ug).max())
    assert joint == int(np.argmax(np.abs(ug)))


def test_gravity_check_uses_the_given_rest_states():
    # at q = 0, G = (1.2, 1.2, 0) and u_g = B^-1 G lies inside a 2 N m box: no warning
    import warnings

    box = InputBounds(-2 * np.ones(3), 2 * np.ones(3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        EnergyBarrier(G_POSITION, 1.7, bounds=box, rest_states=np.zeros((1, 3)))
    with pytest.warns(UserWarning, match="gravity"):
        EnergyBarrier(G_POSITION, 1.7, bounds=box, rest_states=np.full((1, 3), 1.5))


@pytest.mark.parametrize("form", [FeasibilityForm.EQ18, FeasibilityForm.EQ54])
def test_closed_form_feasibility_terms_equal_automatic_differentiation(form):
    ad = EnergyBarrier(G_POSITION, 1.7, Linear(1.5), form)
    cf = EnergyBarrier(G_POSITION, 1.7, Linear(1.5), form, closed_form=True)
    s = GRAVITY_SYSTEM

    def terms(barrier):
        f = barrier.feasibility
        return ca.Function(
            "t",
            [s.x, f.source.delta, f.lower, f.upper],
            [f.b_F_expr, f.Lf_b_F_expr, f.Lg_b_F_expr],
        )

    lo, hi = -np.array([5.0, 4.0, 3.0]), np.array([5.0, 4.0, 3.0])
    for seed in range(5):
        x = np.random.default_rng(200 + seed).uniform(-2, 2, 6)
        for p, q in zip(terms(ad)(x, 0.7, lo, hi), terms(cf)(x, 0.7, lo, hi), strict=True):
            np.testing.assert_allclose(np.asarray(q), np.asarray(p), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("time_varying", [False, True])
def test_closed_form_equals_automatic_differentiation_with_parameters_and_time(time_varying):
    # b(t, x, p): the closed form must state L_f b (and d_t b) in b_D's own t and p
    def h(*args):
        t, x, p = args if time_varying else (0.0, *args)
        return ca.sin(x[0] - p[0] - 0.4 * t) + x[1] * x[2] * p[1] - 0.3

    position = HOCBF(GRAVITY_SYSTEM, h, [Linear(2.0), Linear(1.0)], n_params=2,
                     time_varying=time_varying)  # fmt: skip
    ad = EnergyBarrier(position, alpha_e=lambda p: 1.0 + p[1] ** 2)
    cf = EnergyBarrier(position, alpha_e=lambda p: 1.0 + p[1] ** 2, closed_form=True)

    def terms(barrier):
        f, src = barrier.feasibility, barrier.feasibility.source
        inputs = [src.t, GRAVITY_SYSTEM.x, src.p, src.delta, *f.bound_symbols]
        return ca.Function("t", inputs, [f.b_F_expr, f.Lf_b_F_expr + f.dt_b_F_expr, f.Lg_b_F_expr])

    lo, hi = -np.array([5.0, 4.0, 3.0]), np.array([5.0, 4.0, 3.0])
    rates = (np.array([0.1, 0.0, -0.2]), np.array([0.3, -0.1, 0.0]))  # a time-varying box
    rng = np.random.default_rng(11)
    for _ in range(5):
        t, x, p = rng.uniform(0, 2), rng.uniform(-2, 2, 6), rng.uniform(-1, 1, 2)
        args = (t, x, p, 0.7, lo, hi, *rates)
        for want, got in zip(terms(ad)(*args), terms(cf)(*args), strict=True):
            np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-9, atol=1e-9)


def _position_with_params(x, p):
    return ca.sin(x[0] - p[0]) + x[1] * x[2] - 0.3


def test_alpha_e_from_the_parameters_equals_the_constant_weight():
    position = HOCBF(SYSTEM, _position_with_params, [Linear(2.0), Linear(1.0)], n_params=2)
    shared = EnergyBarrier(position, alpha_e=lambda p: p[1])
    rng = np.random.default_rng(5)
    for _ in range(50):
        offset, weight = rng.uniform(-1, 1), rng.uniform(0.5, 5.0)
        constant_position = HOCBF(
            SYSTEM, lambda x, o=offset: ca.sin(x[0] - o) + x[1] * x[2] - 0.3,
            [Linear(2.0), Linear(1.0)],
        )  # fmt: skip
        constant = EnergyBarrier(constant_position, alpha_e=weight)
        x = rng.standard_normal(6)
        p = np.array([offset, weight])
        assert shared.value(x, params=p) == pytest.approx(constant.value(x), rel=1e-14, abs=1e-14)
        a, c = shared.energy.constraint(x, params=p)
        a0, c0 = constant.energy.constraint(x)
        np.testing.assert_allclose(a, a0, rtol=1e-13, atol=1e-13)
        assert c == pytest.approx(c0, rel=1e-13, abs=1e-13)


def test_alpha_e_function_needs_a_parameterised_barrier_and_a_number_otherwise_positive():
    with pytest.raises(ValueError, match="has none"):
        EnergyBarrier(POSITION, alpha_e=lambda p: p[0])
    with pytest.raises(ValueError, match="> 0"):
        EnergyBarrier(POSITION, alpha_e=0.0)
    with pytest.raises(TypeError, match="number > 0 or a function"):
        EnergyBarrier(POSITION, alpha_e="2")


def test_closed_form_differentiates_b_F_by_the_chain_rule_not_through_m():
    # L_f b_F, L_g b_F of the closed form use b_D's known derivatives: smaller than automatic
    # differentiation of the same b_F expression, which goes through q'^T M(q) q'
    cf = EnergyBarrier(G_POSITION, 1.7, Linear(1.5), closed_form=True)
    f, s = cf.feasibility, GRAVITY_SYSTEM
    ins = [s.x, f.source.delta, f.lower, f.upper]
    chain = ca.Function("c", ins, [f.b_F_expr, f.Lf_b_F_expr, f.Lg_b_F_expr], {"cse": True})
    ad_terms = [f.b_F_expr, s.lie_f(f.b_F_expr), s.lie_g(f.b_F_expr).T]
    ad = ca.Function("a", ins, ad_terms, {"cse": True})
    assert chain.n_instructions() < 0.9 * ad.n_instructions()  # 801 against 1000
    x = np.random.default_rng(3).uniform(-2, 2, 6)
    lo, hi = -np.array([5.0, 4.0, 3.0]), np.array([5.0, 4.0, 3.0])
    for want, got in zip(ad(x, 0.7, lo, hi), chain(x, 0.7, lo, hi), strict=True):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-9, atol=1e-9)
