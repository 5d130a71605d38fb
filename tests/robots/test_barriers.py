"""Robot barriers: values against direct geometry, HOCBF rows against Pinocchio."""

import casadi as ca
import numpy as np
import pytest

import hocbf
from hocbf import HOCBF, EnergyBarrier, Linear
from hocbf.errors import ModelParameterError
from hocbf.robots import (
    Capsule,
    Point,
    halfspace_barriers,
    joint_limit_barriers,
    sphere_barriers,
    sphere_barriers_param,
)

RNG = np.random.default_rng(5)
STATES = RNG.uniform(-1.5, 1.5, (6, 14))
CENTER, RADIUS = np.array([0.4, 0.1, 0.5]), 0.12


def segment_distance_sq(a, b, c, k=20001):
    t = np.linspace(0.0, 1.0, k)[:, None]
    return float(np.min(np.sum((a + t * (b - a) - c) ** 2, axis=1)))


def test_point_sphere_barrier_is_squared_distance_minus_radii(panda):
    (h,) = sphere_barriers(panda, [Point("panda_tcp", radius=0.03)], CENTER, RADIUS)
    for x in STATES:
        p = panda.frame_position("panda_tcp", x[:7])
        assert h(x) == pytest.approx(np.sum((p - CENTER) ** 2) - (RADIUS + 0.03) ** 2, abs=1e-12)


def test_capsule_sphere_barrier_uses_the_closest_point_of_the_segment(panda):
    cap = Capsule("panda_link4", "panda_link6", radius=0.05)
    (h,) = sphere_barriers(panda, [cap], CENTER, RADIUS)
    for x in STATES:
        a = panda.frame_position("panda_link4", x[:7])
        b = panda.frame_position("panda_link6", x[:7])
        expected = segment_distance_sq(a, b, CENTER) - (RADIUS + 0.05) ** 2
        assert h(x) == pytest.approx(expected, abs=1e-8)


def test_parameterised_sphere_barrier_is_an_sx_function_of_x_and_p(panda):
    bodies = [Point("panda_tcp"), Capsule("panda_link2", "panda_link4", 0.06)]
    fixed = sphere_barriers(panda, bodies, CENTER, RADIUS)
    param = sphere_barriers_param(panda, bodies)
    x, p = ca.SX.sym("x", 14), ca.SX.sym("p", 4)
    for hf, hp in zip(fixed, param, strict=True):
        fn = ca.Function("h", [x, p], [hp(x, p)])
        for s in STATES:
            assert float(fn(s, np.r_[CENTER, RADIUS])) == pytest.approx(hf(s), abs=1e-12)
        moved = np.r_[CENTER + [0.1, 0.0, -0.2], 0.2]
        assert float(fn(STATES[0], moved)) == pytest.approx(hp(STATES[0], moved), abs=1e-12)


def test_sphere_hocbf_row_is_twice_the_offset_times_jacobian_times_minv(panda, pin_panda):
    # a = L_g L_f b = db/dq M^-1 = 2 (p - c)^T J_v M^-1, with J_v and M from Pinocchio
    pin, model, data = pin_panda
    (h,) = sphere_barriers(panda, [Point("panda_tcp")], CENTER, RADIUS)
    bar = HOCBF(panda.system, h, [Linear(5.0), Linear(5.0)])
    assert bar.relative_degree == 2
    fid = model.getFrameId("panda_tcp")
    for x in STATES[:3]:
        q = x[:7]
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        p = data.oMf[fid].translation
        a, _ = bar.constraint(x)
        np.testing.assert_allclose(a, np.linalg.solve(M, 2 * J.T @ (p - CENTER)), atol=1e-9)


def test_halfspace_barriers_of_a_capsule_are_its_two_ends(panda):
    hs = halfspace_barriers(panda, [Capsule("panda_link4", "panda_tcp", 0.04)], (0, 0, 2.0), 0.1)
    assert len(hs) == 2
    x = STATES[1]
    for h, frame in zip(hs, ["panda_link4", "panda_tcp"], strict=True):
        assert h(x) == pytest.approx(panda.frame_position(frame, x[:7])[2] - 0.1 - 0.04)


def test_joint_limit_barriers_cover_every_finite_limit(panda):
    hs = joint_limit_barriers(panda, margin=0.01)
    assert len(hs) == 14
    x = STATES[2]
    assert hs[0](x) == pytest.approx(x[0] - (panda.lower[0] + 0.01))
    assert hs[1](x) == pytest.approx(panda.upper[0] - 0.01 - x[0])


def test_bad_bodies_are_refused(panda):
    with pytest.raises(ModelParameterError, match="unknown frame"):
        sphere_barriers(panda, [Point("panda_link99")], CENTER, RADIUS)
    with pytest.raises(ModelParameterError, match="zero length"):
        sphere_barriers(panda, [Capsule("panda_link5", "panda_link6")], CENTER, RADIUS)
    with pytest.raises(TypeError, match="Point or Capsule"):
        sphere_barriers(panda, ["panda_tcp"], CENTER, RADIUS)


@pytest.mark.parametrize("seed", range(4))
def test_energy_identity_on_the_panda_with_gravity(panda, seed):
    # L_f b_D = alpha_e L_f b + qd^T G,  L_g b_D = -qd^T  (M' - 2C skew, B = I)
    (h,) = sphere_barriers(panda, [Point("panda_tcp")], CENTER, RADIUS)
    bar = HOCBF(panda.system, h, [Linear(5.0), Linear(5.0)])
    energy = EnergyBarrier(bar, 2.0)
    s = panda.system
    fn = ca.Function(
        "t",
        [s.x],
        [s.lie_f(energy.energy.b_expr), s.lie_g(energy.energy.b_expr), s.lie_f(bar.b_expr)],
    )
    x = panda.sample_states(1, seed=seed)[0]
    Lf_bD, Lg_bD, Lf_b = (np.asarray(v, dtype=float).reshape(-1) for v in fn(x))
    qd = x[7:]
    np.testing.assert_allclose(Lg_bD, -qd, atol=1e-10)
    expected = 2.0 * Lf_b[0] + qd @ s.gravity_force(x[:7])
    assert Lf_bD[0] == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_a_filter_enforces_an_active_sphere_row(panda):
    # the tool tip 0.2 m from the centre of a 0.12 m sphere, the nominal torque pushing in
    (h,) = sphere_barriers(panda, [Point("panda_tcp")], CENTER, RADIUS)
    bar = HOCBF(panda.system, h, [Linear(5.0), Linear(5.0)])
    flt = hocbf.HOCBFFilter(panda.system, [bar], panda.bounds, compile="vm")
    x = np.r_[0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8, np.zeros(7)]
    a, c = bar.constraint(x)
    u_nom = panda.system.gravity_force(x[:7]) - 8.0 * a / np.linalg.norm(a)
    assert a @ u_nom < c  # the row is active
    res = flt.solve(0.0, x, u_nom)
    assert a @ res.u >= c - 1e-7
    lo, hi = panda.bounds.at(0.0)
    assert np.all(res.u >= lo - 1e-9) and np.all(res.u <= hi + 1e-9)
