"""ControlAffineSystem and EulerLagrangeSystem: shapes, errors and numeric dynamics."""

import casadi as ca
import numpy as np
import pytest

from hocbf import ControlAffineSystem, DimensionError, EulerLagrangeSystem


def pendulum():
    return ControlAffineSystem(
        lambda x: ca.vertcat(x[1], -ca.sin(x[0])), lambda x: ca.vertcat(0, 1), 2, 1, "pendulum"
    )


def test_dynamics_matches_hand_formula():
    sys = pendulum()
    np.testing.assert_allclose(sys.dynamics([0.3, -0.2], [0.5]), [-0.2, -np.sin(0.3) + 0.5])


def test_wrong_f_shape_names_expected_and_received():
    with pytest.raises(DimensionError, match=r"f\(x\) must have shape \(3, 1\), got \(2, 1\)"):
        ControlAffineSystem(lambda x: ca.vertcat(x[0], x[1]), lambda x: ca.SX.zeros(3, 1), 3, 1)


def test_wrong_g_shape_names_expected_and_received():
    with pytest.raises(DimensionError, match=r"g\(x\) must have shape \(2, 2\), got \(2, 1\)"):
        ControlAffineSystem(lambda x: x, lambda x: ca.vertcat(0, 1), 2, 2)


def test_wrong_state_length_in_numeric_call():
    with pytest.raises(DimensionError, match=r"x must have shape \(2,\)"):
        pendulum().dynamics([1.0, 2.0, 3.0], [0.0])


def test_nonpositive_dimensions_rejected():
    with pytest.raises(DimensionError, match="n_states"):
        ControlAffineSystem(lambda x: x, lambda x: x, 0, 1)


def test_euler_lagrange_from_energy_matches_explicit_mass_and_coriolis():
    def T(q, qd):
        return (
            0.5 * (2 + ca.cos(q[1])) * qd[0] ** 2
            + 0.5 * qd[1] ** 2
            + 0.3 * ca.cos(q[1]) * qd[0] * qd[1]
        )

    def M(q):
        return ca.vertcat(
            ca.horzcat(2 + ca.cos(q[1]), 0.3 * ca.cos(q[1])), ca.horzcat(0.3 * ca.cos(q[1]), 1)
        )

    def C(q, qd):  # hand-derived Christoffel form of M above
        s = ca.sin(q[1])
        return ca.vertcat(
            ca.horzcat(-0.5 * s * qd[1], -0.5 * s * qd[0] - 0.3 * s * qd[1]),
            ca.horzcat(0.5 * s * qd[0], 0),
        )

    a = EulerLagrangeSystem.from_kinetic_energy(T, 2)
    b = EulerLagrangeSystem(M, C, 2)
    x, u = np.array([0.4, -0.7, 1.3, 0.2]), np.array([0.5, -1.0])
    np.testing.assert_allclose(a.mass(x[:2]), b.mass(x[:2]), atol=1e-14)
    np.testing.assert_allclose(a.coriolis(x[:2], x[2:]), b.coriolis(x[:2], x[2:]), atol=1e-14)
    np.testing.assert_allclose(a.dynamics(x, u), b.dynamics(x, u), atol=1e-12)
    # M qdd + C qd = u holds for the computed acceleration
    qdd = a.dynamics(x, u)[2:]
    np.testing.assert_allclose(a.mass(x[:2]) @ qdd + a.coriolis(x[:2], x[2:]) @ x[2:], u)
