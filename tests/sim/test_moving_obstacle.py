"""A moving disc: a time-varying, parameterised barrier equals the same disc with time as
an extra state (t' = 1), over a closed loop; its psi chain matches finite differences."""

import casadi as ca
import numpy as np
import pytest

import hocbf
from hocbf import simulate
from hocbf.controllers import Compilable
from hocbf.models import double_integrator

RADIUS, DT = 0.3, 0.01
TOL = 1e-9
ALPHAS = [hocbf.Linear(2.0), hocbf.Linear(3.0)]


def moving_disc(t, x, p):
    """|p - (c0 + v t)|^2 - r^2 [m^2]; the parameters p = [c0 (2,), v (2,)]."""
    d = x[:2] - (p[:2] + p[2:4] * t)
    return ca.dot(d, d) - RADIUS**2


def augmented():
    """The double integrator with a clock: x = [p, v, tau], tau' = 1."""
    g = ca.vertcat(ca.SX.zeros(2, 2), ca.SX.eye(2), ca.SX.zeros(1, 2))
    f = lambda x: ca.vertcat(x[2:4], 0, 0, 1)  # noqa: E731
    return hocbf.ControlAffineSystem(f, lambda x: g, 5, 2, name="double_integrator_clock")


def estimates(t):
    """Noisy (c0, v) as a perception stack re-estimates them each step (seeded per step)."""
    rng = np.random.default_rng(int(round(t / DT)))
    return np.array([1.2, -0.6, 0.0, 0.35]) + 0.02 * rng.standard_normal(4)


def law(t, x):
    return ca.fmin(ca.fmax(3.0 * (ca.DM([2.5, 0.0]) - x[:2]) - 2.5 * x[2:4], -1.5), 1.5)


def filters(kind):
    plain, clock = double_integrator(2), augmented()
    bounds = hocbf.InputBounds([-1.5] * 2, [1.5] * 2)
    tv = hocbf.HOCBF(plain, moving_disc, ALPHAS, name="disc", n_params=4, time_varying=True)
    ts = hocbf.HOCBF(clock, lambda x, p: moving_disc(x[4], x, p), ALPHAS, name="disc", n_params=4)
    make = {"plain": hocbf.HOCBFFilter, "feasibility": hocbf.FeasibilityGuaranteedFilter}[kind]
    return (plain, tv, make(plain, tv, bounds)), (clock, ts, make(clock, ts, bounds))


@pytest.mark.parametrize("kind", ["plain", "feasibility"])
def test_time_varying_barrier_equals_time_as_a_state_over_a_closed_loop(kind):
    (plain, tv, f_tv), (clock, ts, f_ts) = filters(kind)
    kwargs = dict(dt=DT, duration=3.0, params=estimates)
    a = simulate(plain, Compilable(law, 4, 2), f_tv, x0=np.zeros(4), **kwargs)
    b = simulate(clock, Compilable(law, 5, 2), f_ts, x0=np.zeros(5), **kwargs)
    assert np.abs(a.x - b.x[:, :4]).max() <= TOL
    assert np.abs(a.u - b.u).max() <= TOL
    assert np.abs(b.x[:, 4] - a.t).max() <= TOL  # RK4 integrates the clock exactly
    assert [s.name for s in a.status] == [s.name for s in b.status]
    # the filter acted, and the two barriers agree along the run
    assert np.abs(a.u - a.u_nom).max() > 0.1
    P = np.array([estimates(t) for t in a.t])
    np.testing.assert_allclose(a.barrier_values(tv, P), b.barrier_values(ts, P), atol=TOL)
    if kind == "feasibility":
        np.testing.assert_allclose(a.info["b_F"], b.info["b_F"], atol=TOL)


@pytest.mark.parametrize("seed", range(4))
def test_time_varying_psi_chain_matches_finite_differences(seed):
    system = double_integrator(2)
    barrier = hocbf.HOCBF(system, moving_disc, ALPHAS, n_params=4, time_varying=True)
    rng = np.random.default_rng(seed)
    x, p, u = rng.standard_normal(4), rng.standard_normal(4), rng.standard_normal(2)
    t = rng.uniform(0.0, 3.0)
    xdot = np.concatenate([x[2:], u])  # f(x) + g(x) u of the double integrator
    h = 1e-5

    def rate(fn):
        """d/ds fn(x + s xdot, t + s) at s = 0, by central differences."""
        return (fn(x + h * xdot, t + h) - fn(x - h * xdot, t - h)) / (2 * h)

    psi = barrier.psi(x, t, p)
    # psi_1 = db/dt + alpha_1(b), db/dt = partial_t b + L_f b (b has no input term)
    db = rate(lambda y, s: barrier.value(y, s, p))
    assert psi[1] - 2.0 * psi[0] == pytest.approx(db, rel=1e-7, abs=1e-8)
    # the row: a u - c = d psi_1 / dt + alpha_2(psi_1) along x' = f + g u
    dpsi1 = rate(lambda y, s: barrier.psi(y, s, p)[1])
    a_row, c = barrier.constraint(x, t, p)
    assert a_row @ u - c == pytest.approx(dpsi1 + 3.0 * psi[1], rel=1e-7, abs=1e-7)
    # the partial derivative in t is there: the disc frozen at time t has another chain
    frozen = hocbf.HOCBF(system, lambda y, q: moving_disc(t, y, q), ALPHAS, n_params=4)
    assert abs(frozen.psi(x, 0.0, p)[1] - psi[1]) > 1e-3
