"""simulate: RK4 order, a safe closed loop, save/load, and clear errors."""

import casadi as ca
import numpy as np
import pytest

from hocbf import (
    HOCBF,
    ControlAffineSystem,
    HOCBFFilter,
    InputBounds,
    Linear,
    QPStatus,
    SimulationError,
    Trajectory,
    simulate,
)
from hocbf.models.double_integrator import disc_obstacle, double_integrator


def test_rk4_is_fourth_order_on_a_linear_system():
    # x' = -x + u with u = 0: exact x(1) = e^-1
    sys = ControlAffineSystem(lambda x: -x, lambda x: ca.SX.ones(1, 1), 1, 1)
    errors = []
    steps = [0.1, 0.05, 0.025]
    for dt in steps:
        traj = simulate(sys, lambda t, x: [0.0], x0=[1.0], dt=dt, duration=1.0)
        errors.append(abs(traj.x[-1, 0] - np.exp(-1.0)))
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert slope == pytest.approx(4.0, abs=0.15)


def go_to_goal(goal):
    def controller(t, x):
        return np.clip(4.0 * (goal - x[:2]) - 3.0 * x[2:], -1.0, 1.0)

    return controller


def test_double_integrator_closed_loop_stays_safe_while_nominal_collides():
    sys = double_integrator(2)
    bar = HOCBF(sys, disc_obstacle((1.0, 0.05), 0.3), [Linear(2.0), Linear(2.0)])
    flt = HOCBFFilter(sys, bar, InputBounds([-1.0, -1.0], [1.0, 1.0]))
    ctrl = go_to_goal(np.array([2.0, 0.0]))
    x0 = [0.0, 0.0, 0.0, 0.0]
    safe = simulate(sys, ctrl, flt, x0=x0, dt=0.01, duration=8.0)
    unsafe = simulate(sys, ctrl, None, x0=x0, dt=0.01, duration=8.0)
    b_safe = np.array([bar.value(x) for x in safe.x])
    b_unsafe = np.array([bar.value(x) for x in unsafe.x])
    assert b_unsafe.min() < 0  # the nominal controller alone drives through the disc
    assert b_safe.min() >= 0
    assert safe.count(QPStatus.OPTIMAL) == safe.n_steps
    assert np.linalg.norm(safe.x[-1, :2] - [2.0, 0.0]) < 0.3  # and still gets near the goal


def test_save_load_round_trip(tmp_path):
    sys = double_integrator(1)
    bar = HOCBF(sys, lambda x: 1.0 - x[0], [Linear(1.0), Linear(1.0)])
    flt = HOCBFFilter(sys, bar, InputBounds([-1.0], [1.0]))
    traj = simulate(sys, lambda t, x: [0.5], flt, x0=[0.0, 0.0], dt=0.05, duration=1.0)
    path = traj.save(tmp_path / "run")
    back = Trajectory.load(path)
    np.testing.assert_array_equal(back.x, traj.x)
    np.testing.assert_array_equal(back.info["b"], traj.info["b"])
    assert list(back.status) == list(traj.status)
    assert back.metadata["dt"] == 0.05 and "casadi" in back.metadata["versions"]


def test_nonfinite_state_names_the_step():
    sys = ControlAffineSystem(lambda x: x**2, lambda x: ca.SX.ones(1, 1), 1, 1)
    with pytest.raises(SimulationError, match="non-finite at step"):
        simulate(sys, lambda t, x: [0.0], x0=[1.0], dt=0.1, duration=20.0)


def test_nonfinite_controller_output_is_reported():
    sys = double_integrator(1)
    with pytest.raises(SimulationError, match="controller output is not finite at step 0"):
        simulate(sys, lambda t, x: [np.nan], x0=[0.0, 0.0], dt=0.1, duration=1.0)


def test_bad_step_rejected():
    with pytest.raises(ValueError, match="dt must be"):
        simulate(double_integrator(1), lambda t, x: [0.0], x0=[0.0, 0.0], dt=0.0)
