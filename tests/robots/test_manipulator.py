"""Manipulator.from_urdf: the paper's arm equals PlanarArm3; the Panda equals Pinocchio."""

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from hocbf.errors import ModelParameterError
from hocbf.models import PlanarArm3
from hocbf.robots import Manipulator

DATA = Path(__file__).parent / "data"
PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]

RNG = np.random.default_rng(11)
STATES3 = RNG.uniform(-3, 3, (8, 6))
STATES7 = RNG.uniform(-2, 2, (6, 14))


def test_planar_urdf_reproduces_planar_arm3_mass_matrix(planar):
    arm = PlanarArm3()
    for x in STATES3:
        np.testing.assert_allclose(planar.system.mass(x[:3]), arm.mass(x[:3]), rtol=0, atol=1e-12)


def test_planar_urdf_reproduces_planar_arm3_coriolis_matrix(planar):
    arm = PlanarArm3()
    for x in STATES3:
        C = planar.system.coriolis(x[:3], x[3:])
        np.testing.assert_allclose(C, arm.coriolis(x[:3], x[3:]), rtol=0, atol=1e-12)


def test_planar_urdf_has_no_gravity_in_its_horizontal_plane(planar):
    for x in STATES3:
        assert np.abs(planar.system.gravity_force(x[:3])).max() < 1e-12


def test_planar_urdf_end_effector_is_eq45(planar):
    arm = PlanarArm3()
    for x in STATES3:
        p = planar.frame_position("end_effector", x[:3])
        np.testing.assert_allclose(p, np.r_[arm.end_effector(x[:3]), 0.0], atol=1e-12)


def _pin_terms(pin_panda, q, qd):
    pin, model, data = pin_panda
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    return (
        M,
        pin.nonLinearEffects(model, data, q, qd),
        pin.computeGeneralizedGravity(model, data, q),
    )


def test_panda_mass_matrix_equals_pinocchio(panda, pin_panda):
    for x in STATES7:
        M_ref, _, _ = _pin_terms(pin_panda, x[:7], x[7:])
        np.testing.assert_allclose(panda.system.mass(x[:7]), M_ref, rtol=0, atol=1e-10)


def test_panda_bias_and_gravity_equal_pinocchio(panda, pin_panda):
    # pinocchio's gravity is 9.81 m/s^2, as given to from_urdf (adam's default is 9.80665)
    s = panda.system
    for x in STATES7:
        q, qd = x[:7], x[7:]
        _, bias_ref, g_ref = _pin_terms(pin_panda, q, qd)
        np.testing.assert_allclose(s.gravity_force(q), g_ref, rtol=0, atol=1e-10)
        bias = s.coriolis(q, qd) @ qd + s.gravity_force(q)
        np.testing.assert_allclose(bias, bias_ref, rtol=0, atol=1e-10)


def test_panda_forward_dynamics_equal_pinocchio_aba(panda, pin_panda):
    pin, model, data = pin_panda
    u = RNG.uniform(-10, 10, 7)
    for x in STATES7:
        qdd_ref = pin.aba(model, data, x[:7], x[7:], u)
        np.testing.assert_allclose(panda.system.dynamics(x, u)[7:], qdd_ref, rtol=1e-10, atol=1e-9)


def test_panda_frame_position_equals_pinocchio(panda, pin_panda):
    pin, model, data = pin_panda
    fid = model.getFrameId("panda_tcp")
    for x in STATES7:
        pin.framesForwardKinematics(model, data, x[:7])
        np.testing.assert_allclose(
            panda.frame_position("panda_tcp", x[:7]), data.oMf[fid].translation, atol=1e-12
        )


def test_coriolis_from_the_newton_euler_term_equals_christoffel(planar):
    other = Manipulator.from_urdf(DATA / "planar_arm3.urdf", coriolis="christoffel")
    for x in STATES3:
        np.testing.assert_allclose(
            planar.system.coriolis(x[:3], x[3:]), other.system.coriolis(x[:3], x[3:]), atol=1e-12
        )


def test_panda_mdot_minus_2c_is_skew(panda):
    assert panda.system.skew_defect(panda.sample_states(10, seed=4)) < 1e-12


def test_limits_and_torque_bounds_come_from_the_urdf(panda):
    assert panda.joint_names == PANDA_JOINTS
    np.testing.assert_allclose(panda.effort_limits, [87, 87, 87, 87, 12, 12, 12])
    np.testing.assert_allclose(panda.lower[[3, 5]], [-3.0718, -0.0175])
    np.testing.assert_allclose(panda.velocity_limits, [2.175] * 4 + [2.61] * 3)
    lo, hi = panda.bounds.at(0.0)
    np.testing.assert_allclose(hi, panda.effort_limits)
    np.testing.assert_allclose(lo, -panda.effort_limits)


def test_unselected_joints_are_frozen_at_zero(panda):
    six = Manipulator.from_urdf(DATA / "panda7.urdf", joints=PANDA_JOINTS[:6])
    assert six.n_dof == 6
    for x in STATES7:
        q7 = np.r_[x[:6], 0.0]
        np.testing.assert_allclose(
            six.system.mass(x[:6]), panda.system.mass(q7)[:6, :6], atol=1e-12
        )


PRISMATIC = """<robot name="slider">
  <link name="a"/><link name="b"><inertial><mass value="1"/>
  <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="c"><inertial><mass value="1"/>
  <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="spin" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
  <limit lower="-1" upper="1" effort="3" velocity="1"/></joint>
  <joint name="rail" type="prismatic"><parent link="b"/><child link="c"/><axis xyz="1 0 0"/>
  <origin xyz="0.5 0 0"/><limit lower="0" upper="0.2" effort="10" velocity="1"/></joint>
</robot>"""


def test_prismatic_joints_are_refused_by_name():
    with pytest.raises(ModelParameterError, match="'rail' is prismatic"):
        Manipulator.from_urdf(PRISMATIC)


def test_a_prismatic_joint_left_out_is_frozen():
    robot = Manipulator.from_urdf(PRISMATIC, joints=["spin"])
    # two unit masses, the second 0.5 m out: M = 1 + 1 + 1 * 0.5^2 (both izz and m r^2)
    np.testing.assert_allclose(robot.system.mass([0.3]), [[2.25]], atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"joints": ["nope"]}, "not in the URDF"),
        ({"frames": ["nowhere"]}, "not links of the URDF"),
        ({"gravity": (0, -9.81)}, "gravity must be 3"),
    ],
)
def test_bad_arguments_are_named(kwargs, match):
    with pytest.raises(ModelParameterError, match=match):
        Manipulator.from_urdf(DATA / "planar_arm3.urdf", **kwargs)


def test_missing_effort_limits_make_bounds_refuse():
    robot = Manipulator.from_urdf(PRISMATIC.replace('effort="3"', 'effort="0"'), joints=["spin"])
    with pytest.raises(ModelParameterError, match="effort"):
        _ = robot.bounds


def test_frame_position_is_symbolic_for_sx(planar):
    q = ca.SX.sym("q", 3)
    p = planar.frame_position("end_effector", q)
    assert isinstance(p, ca.SX) and p.shape == (3, 1)


def test_kinetic_energy_is_conserved_under_gravity_compensation(panda):
    # u = G(q) leaves M q'' + C q' = 0, so d/dt 1/2 q'^T M q' = 1/2 q'^T (M' - 2C) q' = 0
    s, dt = panda.system, 1e-3
    x = np.r_[0.2, -0.4, 0.3, -2.0, 0.1, 1.6, 0.5, 0.8, -0.6, 0.5, 0.7, -0.9, 1.0, 1.2]
    T0 = s.kinetic_energy(x)

    def f(y):
        return s.dynamics(y, s.gravity_force(y[:7]))

    for _ in range(300):  # RK4, 0.3 s
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert s.kinetic_energy(x) == pytest.approx(T0, rel=1e-8)


def test_an_unknown_coriolis_form_is_named():
    with pytest.raises(ValueError, match="coriolis must be one of"):
        Manipulator.from_urdf(DATA / "planar_arm3.urdf", coriolis="guess")
