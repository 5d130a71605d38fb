"""disturbance= on the competing filters (braking, PACBF, backup): a zero bound changes
nothing, each row's constant moves by the worst case of d (coefficient by central finite
differences in NumPy), and along the true disturbed dynamics with an adversarial d the
robust filter stays safe where the nominal one does not."""

import acc_example as acc
import casadi as ca
import numpy as np
import pendulum_example as pe
import pytest
from test_backup_filter import samples

import hocbf
from hocbf import BackupCBFFilter, BrakingCBFFilter, Disturbance, PACBFFilter
from hocbf.errors import ArgumentTypeError, DimensionError, RelativeDegreeError
from hocbf.models import double_integrator
from hocbf.sim.plant import ModelPlant

RNG = np.random.default_rng(19)
PLANE = double_integrator(2)
G_PLANE = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
BOX = hocbf.InputBounds([-2.0, -2.0], [2.0, 2.0])
R, A_MAX, FD = 1.0, 4.0, 1e-6
CASES = [(np.array([0.3, 0.7]), True), (np.array([0.1, 0.2, 0.3, 0.7]), False)]


def disc(x):
    return x[0] ** 2 + x[1] ** 2 - R**2


def gradient(fn, x):
    """Central differences of a NumPy scalar function: (n,)."""
    return np.array([(fn(x + FD * e) - fn(x - FD * e)) / (2 * FD) for e in np.eye(x.size)])


def braking_H(x):
    p, v = x[:2], x[2:]
    return p @ p - R**2 - min(2 * p @ v, 0.0) ** 2 / (2 * A_MAX)


def plane_states(k):
    out = []
    while len(out) < k:
        x = np.concatenate([RNG.uniform(-3, 3, 2), RNG.uniform(-2, 2, 2)])
        if x[:2] @ x[:2] > 1.2 * R**2 and abs(x[0]) > 0.05 and abs(x[1]) > 0.05:
            out.append(x)
    return out


def braking(dist=None):
    return BrakingCBFFilter(PLANE, disc, BOX, a_max=A_MAX, disturbance=dist)


def pacbf(dist=None):
    return PACBFFilter(PLANE, disc, BOX, disturbance=dist)


def backup(dist=None):
    return BackupCBFFilter(pe.SYSTEM, pe.constraints, pe.backup, pe.BOUNDS, pe.HORIZON,
                           backup_set=pe.backup_set, n_samples=10, disturbance=dist)  # fmt: skip


def pacbf_state():
    return np.append(plane_states(1)[0], RNG.uniform(0.0, 2.0))


def backup_state():
    return np.array([RNG.uniform(-0.4, 0.4), RNG.uniform(-0.8, 0.8)])


MAKERS = [
    (braking, lambda: plane_states(1)[0], 2, False),
    (pacbf, pacbf_state, 2, True),
    (backup, backup_state, 1, False),
]


@pytest.mark.parametrize("cls", [BrakingCBFFilter, PACBFFilter, BackupCBFFilter])
def test_each_takes_disturbance_keyword_only_default_none(cls):
    p = __import__("inspect").signature(cls).parameters["disturbance"]
    assert p.kind is p.KEYWORD_ONLY and p.default is None


@pytest.mark.parametrize(("make", "state", "q", "aug"), MAKERS)
@pytest.mark.parametrize("matched", [True, False])
def test_a_zero_bound_gives_the_same_step_as_no_disturbance(make, state, q, aug, matched):
    n = 2 if make is backup else 4
    zero = Disturbance(np.zeros(q if matched else n), matched=matched)
    nominal, robust = make(), make(zero)
    for _ in range(40):
        x = state()
        u_nom = RNG.uniform(-3, 3, q + aug)
        a, b = nominal.solve(0.0, x, u_nom), robust.solve(0.0, x, u_nom)
        assert a.status is b.status
        np.testing.assert_array_equal(a.u, b.u)
        qa, qb = nominal.build_qp(0.0, x, u_nom), robust.build_qp(0.0, x, u_nom)
        np.testing.assert_allclose(qa.A, qb.A, rtol=0, atol=1e-12)
        np.testing.assert_allclose(qa.c, qb.c, rtol=0, atol=1e-12)


def first_rows(filters, x, nu):
    """(A[0], c[0]) of each filter's QP at x, u_nom = 0 (nu inputs)."""
    return [(q.A[0], q.c[0]) for q in (f.build_qp(0.0, x, np.zeros(nu)) for f in filters)]


@pytest.mark.parametrize(("make", "state", "q", "aug"), MAKERS)
def test_the_estimated_block_with_no_estimate_equals_the_declared_bound(make, state, q, aug):
    bound = np.linspace(0.2, 0.5, q)
    fixed, est = make(Disturbance(bound)), make(Disturbance(bound, estimated=True))
    assert est.parameters == {"disturbance": 2 * q}
    block = np.concatenate([np.zeros(q), bound])
    for _ in range(20):
        x, u_nom = state(), RNG.uniform(-3, 3, q + aug)
        a, b = fixed.solve(0.0, x, u_nom), est.solve(0.0, x, u_nom, params=block)
        assert a.status is b.status
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-12)


def unscale(A_row, a_true):
    """The step's row scale s (a_true / s = A_row): 1 for a zero row."""
    top = np.abs(A_row).max()
    return np.abs(a_true).max() / top if top > 0 else 1.0


@pytest.mark.parametrize(("bound", "matched"), CASES)
def test_the_braking_row_moves_by_the_worst_case_of_d(bound, matched):
    nominal, robust = braking(), braking(Disturbance(bound, matched=matched))
    moved = 0
    for x in plane_states(200):
        (A0, c0), (A1, c1) = first_rows((nominal, robust), x, 2)
        np.testing.assert_array_equal(A0, A1)
        grad = gradient(braking_H, x)
        a = grad @ G_PLANE  # L_g H: the row's coefficient of u (and of a matched d)
        v = a if matched else grad
        s = unscale(A1, a)
        assert (c1 - c0) * s == pytest.approx(np.abs(v) @ bound, rel=1e-6, abs=1e-8)
        moved += np.abs(v) @ bound > 0
    assert moved > 50  # approaching states (h' < 0) carry a margin in both cases


def pacbf_psi1(xa, bound, matched):
    """The (robust) psi_1 of the disc with alphas Linear(1): L_f h [- |grad h| . bound] +
    p_1 h."""
    p, v = xa[:2], xa[2:4]
    margin = 0.0 if matched else np.abs(2 * p) @ bound[:2]
    return 2 * p @ v - margin + xa[4] * disc(xa)


@pytest.mark.parametrize(("bound", "matched"), CASES)
def test_the_pacbf_row_carries_the_margin_and_the_unmatched_chain(bound, matched):
    nominal, robust = pacbf(), pacbf(Disturbance(bound, matched=matched))
    f = lambda xa: np.concatenate([xa[2:4], np.zeros(3)])  # noqa: E731
    for _ in range(100):
        xa = pacbf_state()
        (A0, c0), (A1, c1) = first_rows((nominal, robust), xa, 3)
        psi1 = lambda y: pacbf_psi1(y, bound, matched)  # noqa: E731
        grad = gradient(psi1, xa)
        a_u = grad[:4] @ G_PLANE
        s = unscale(A1[:2], a_u)
        np.testing.assert_allclose(A1[:2] * s, a_u, rtol=1e-6, atol=1e-8)
        worst = np.abs(a_u if matched else grad[:4]) @ bound
        if matched:
            np.testing.assert_array_equal(A0, A1)
            assert (c1 - c0) * s == pytest.approx(worst, rel=1e-6, abs=1e-8)
        else:  # the whole robust row: -(L_f psi1 - |grad_x psi1| . bound) - p2_ref psi1
            want = -(grad @ f(xa)) + worst - 1.0 * psi1(xa)
            assert c1 * s == pytest.approx(want, rel=1e-6, abs=1e-7)


@pytest.mark.parametrize(("bound", "matched"), [(np.array([0.4]), True),
                                                (np.array([0.05, 0.4]), False)])  # fmt: skip
def test_each_backup_row_moves_by_the_worst_case_along_the_sensitivity(bound, matched):
    nominal, robust = backup(), backup(Disturbance(bound, matched=matched))
    for _ in range(20):
        x = backup_state()
        q0, q1 = (f.build_qp(0.0, x, np.zeros(1)) for f in (nominal, robust))
        np.testing.assert_array_equal(q0.A, q1.A)
        J = np.array(
            [(samples(x + FD * e, 10) - samples(x - FD * e, 10)) / (2 * FD) for e in np.eye(2)]
        ).T  # fmt: skip  (rows, 2): grad h(phi_i) Q_i
        assert J.shape[0] == q1.A.shape[0] == 21
        for i in range(J.shape[0]):
            a = J[i, 1:]  # g = (0, 1)
            v = a if matched else J[i]
            s = unscale(q1.A[i], a)
            assert (q1.c[i] - q0.c[i]) * s == pytest.approx(np.abs(v) @ bound, rel=1e-5, abs=1e-8)


# -- closed loops along the true disturbed dynamics ------------------------------------
LINE = double_integrator(1)
LINE_BOX = hocbf.InputBounds([-2.0], [2.0])
PUSH = 0.5  # m/s^2, the disturbance bound


def line_plant(d):
    """x' = (v, u + d(x)): the double integrator with a matched d (CasADi in x)."""
    f, g = (lambda x: ca.vertcat(x[1], d(x))), (lambda x: ca.vertcat(0.0, 1.0))
    return ModelPlant(hocbf.ControlAffineSystem(f, g, 2, 1, "line+d"))


def min_wall(flt, d, x0):
    traj = hocbf.simulate(LINE, lambda t, x: np.array([-1.0]), flt, x0=x0, dt=0.01,
                          duration=8.0, plant=line_plant(d))  # fmt: skip
    return traj.x[:, 0].min()


def test_braking_stays_safe_under_the_adversarial_d_where_the_nominal_does_not():
    # wall h = p >= 0 approached at 2 m/s, nominal input pushes in. The row's coefficient is
    # -(min(v, 0) / a_max) >= 0, so d = -bound sign(coefficient) pushes into the wall
    # whenever the row acts; a_max = 1 <= 2 - 0.5 is a braking bound under that d
    d = lambda x: -PUSH * ca.sign(-ca.fmin(x[1], 0.0))  # noqa: E731
    make = lambda dist: BrakingCBFFilter(LINE, lambda x: x[0], LINE_BOX, a_max=1.0,  # noqa: E731
                                         disturbance=dist)  # fmt: skip
    assert min_wall(make(None), d, [3.0, -2.0]) < -0.1  # measured -0.39
    assert min_wall(make(Disturbance([PUSH])), d, [3.0, -2.0]) >= 0.0  # measured +4.9e-4


def test_backup_stays_safe_under_the_adversarial_d_where_the_nominal_does_not():
    # backup u_b = 1 (brake away from the wall), S_B = {v >= 0}; every row's coefficient is
    # tau_i > 0, so d = -bound pushes into the wall. 60 samples over 3 s: the sampling gap
    # of the undisturbed nominal loop is then below its margin (min p +5.6e-4)
    d = lambda x: -PUSH + 0 * x[0]  # noqa: E731
    make = lambda dist: BackupCBFFilter(  # noqa: E731
        LINE, lambda x: x[0], lambda x: 1.0 + 0 * x[0], LINE_BOX, horizon=3.0,
        backup_set=lambda x: x[1], n_samples=60, disturbance=dist)  # fmt: skip
    assert min_wall(make(None), d, [3.0, -1.0]) < -0.01  # measured -0.025
    assert min_wall(make(Disturbance([PUSH])), d, [3.0, -1.0]) >= 0.0  # measured +5.6e-4


def test_pacbf_keeps_the_acc_gap_under_the_adversarial_d_where_the_nominal_does_not():
    # the row's u-coefficient is L_g psi_1 = -1 (psi_1 = z' + p_1 alpha_1(z - 10)), so
    # d = -bound sign(-1) = +bound accelerates the ego toward the lead
    true = hocbf.ControlAffineSystem(
        lambda x: ca.vertcat(x[1], -acc.resistance(x[1]) / acc.M + PUSH, acc.V_LEAD - x[1], 0),
        lambda x: ca.DM([[0, 0], [1, 0], [0, 0], [0, 1]]), 4, 2, "acc+p+d",
    )  # fmt: skip
    gaps = []
    for dist in (None, Disturbance([PUSH])):
        flt = acc.pacbf(disturbance=dist)
        traj = hocbf.simulate(flt.system, flt.nominal(acc.NOMINAL), flt,
                              x0=flt.initial_state(acc.X0), dt=acc.DT,
                              duration=acc.DT * acc.STEPS, plant=ModelPlant(true))  # fmt: skip
        assert all(s is hocbf.QPStatus.OPTIMAL for s in traj.status)
        gaps.append((traj.x[:, 2] - acc.GAP_MIN).min())
    assert gaps[0] < -1.0  # measured -2.2 m
    assert gaps[1] >= 0.0  # measured +0.17 m


# -- bad input ---------------------------------------------------------------------------
@pytest.mark.parametrize(("make", "q", "n"), [(braking, 2, 4), (pacbf, 2, 4), (backup, 1, 2)])
def test_bad_bounds_are_refused_as_by_the_papers_filters(make, q, n):
    with pytest.raises(DimensionError, match=f"needs {q} .matched"):
        make(Disturbance([0.1] * (q + 1)))
    with pytest.raises(DimensionError, match=f"needs {n} .unmatched"):
        make(Disturbance([0.1] * (n + 1), matched=False))
    with pytest.raises(ArgumentTypeError, match="disturbance must be a hocbf.Disturbance"):
        make([0.1] * q)
    for bad in ([-0.1] * q, [np.nan] * q):
        with pytest.raises(ValueError, match="bound must be finite and >= 0"):
            make(Disturbance(bad))


def test_pacbf_refuses_an_unmatched_chain_that_reaches_the_input_early():
    # the system of tests/core/test_robust_terms.py: relative degree 3, but the robust
    # psi_1 holds |x1| bound_1 and u1 drives x1
    f = lambda x: ca.vertcat(x[3], 0, 0, x[4], 0)  # noqa: E731
    g = lambda x: ca.vertcat(ca.horzcat(0, 0), ca.horzcat(1, 0), ca.horzcat(x[1], 0),  # noqa: E731
                             ca.horzcat(0, 0), ca.horzcat(0, 1))  # fmt: skip
    odd = hocbf.ControlAffineSystem(f, g, 5, 2, "odd")
    b = lambda x: x[0] + x[2] - x[1] ** 2 / 2  # noqa: E731
    box = hocbf.InputBounds([-1.0, -1.0], [1.0, 1.0])
    PACBFFilter(odd, b, box, disturbance=Disturbance([0.1, 0.1]))  # matched: fine
    with pytest.raises(RelativeDegreeError, match="robust chain's psi_1 depends on the inputs"):
        PACBFFilter(odd, b, box, disturbance=Disturbance([0.1] * 5, matched=False))
