"""ControlAffineSystem and EulerLagrangeSystem: shapes, errors and numeric dynamics."""

import casadi as ca
import numpy as np
import pytest

from hocbf import ControlAffineSystem, DimensionError, EulerLagrangeSystem
from hocbf.core.system import function_name
from hocbf.errors import ArgumentTypeError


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


def _drift(x):
    return ca.vertcat(x[1], 0)


def _input(x):
    return ca.vertcat(0, 1)


def test_names_with_spaces_and_symbols_simply_work():
    system = ControlAffineSystem(_drift, _input, 2, 1, name="my system (v2) - α")
    assert system.name == "my system (v2) - α"
    np.testing.assert_allclose(system.dynamics([0.0, 1.0], [2.0]), [1.0, 2.0])


@pytest.mark.parametrize(
    "name, suffix, expected",
    [
        ("my system", "fg", "my_system_fg"),
        ("2link", "M", "f_2link_M"),
        ("a-b", "x", "a_b_x"),
        ("a__b ", "fg", "a_b_fg"),
    ],
)
def test_function_name_is_a_valid_casadi_name(name, suffix, expected):
    assert function_name(name, suffix) == expected
    ca.Function(function_name(name, suffix), [ca.SX.sym("x")], [ca.SX(1.0)])


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"n_states": "2"}, DimensionError, r"n_states must be a positive integer, got '2'"),
        ({"n_states": True}, DimensionError, r"n_states must be a positive integer, got True"),
        ({"n_controls": 1.5}, DimensionError, r"n_controls must be a positive integer"),
        ({"n_states": float("nan")}, DimensionError, r"n_states must be a positive integer"),
        ({"name": 3}, ArgumentTypeError, r"name must be a string, got 3"),
        ({"f": None}, ArgumentTypeError, r"f must be a callable"),
        ({"g": 2.0}, ArgumentTypeError, r"g must be a callable"),
        ({"f": lambda x: "drift"}, ArgumentTypeError, r"f\(x\) must return a CasADi SX"),
    ],
)
def test_bad_arguments_raise_named_errors(kwargs, error, message):
    args = {"f": _drift, "g": _input, "n_states": 2, "n_controls": 1, **kwargs}
    with pytest.raises(error, match=message):
        ControlAffineSystem(**args)


def test_integral_float_dimensions_are_accepted():
    assert ControlAffineSystem(_drift, _input, 2.0, 1).n_states == 2
