"""Trajectory.barrier_values (vectorised b over a run) and Trajectory.equals / ==."""

from dataclasses import replace
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest

from hocbf import HOCBF, DimensionError, HOCBFFilter, InputBounds, Linear, QPStatus, simulate
from hocbf.models.double_integrator import disc_obstacle, double_integrator


@pytest.fixture(scope="module")
def run():
    system = double_integrator(2)
    barrier = HOCBF(system, disc_obstacle((1.0, 0.05), 0.3), [Linear(2.0), Linear(2.0)])
    flt = HOCBFFilter(system, barrier, InputBounds([-1.0, -1.0], [1.0, 1.0]), compile="vm")
    goal = np.array([2.0, 0.0])

    def controller(t, x):
        return np.clip(4.0 * (goal - x[:2]) - 3.0 * x[2:], -1.0, 1.0)

    traj = simulate(system, controller, flt, x0=[0, 0, 0, 0], dt=0.01, duration=1.5)
    return system, barrier, traj


def moving_disc(system, radius=0.3):
    """A barrier on the new contract: disc centred at p = (cx, cy) moving as cx + t."""
    t, p = ca.SX.sym("t"), ca.SX.sym("p", 2)
    x = system.x
    d = x[:2] - ca.vertcat(p[0] + t, p[1])
    fn = ca.Function("b", [t, x, p], [ca.dot(d, d) - radius**2])
    return SimpleNamespace(value_function=fn, n_params=2, time_varying=True, name="moving")


def moving_disc_loop(traj, P, radius=0.3):
    return np.array(
        [
            (x[0] - P[k, 0] - t) ** 2 + (x[1] - P[k, 1]) ** 2 - radius**2
            for k, (t, x) in enumerate(zip(traj.t, traj.x, strict=True))
        ]
    )


def test_barrier_values_match_a_loop_over_barrier_value(run):
    _, barrier, traj = run
    expected = np.array([barrier.value(x) for x in traj.x])
    values = traj.barrier_values(barrier)
    assert values.shape == (traj.n_steps + 1,)
    np.testing.assert_allclose(values, expected, rtol=1e-12, atol=1e-14)


def test_barrier_values_with_constant_params_match_a_loop(run):
    system, _, traj = run
    p = np.array([0.5, -0.2])
    P = np.broadcast_to(p, (len(traj.t), 2))
    values = traj.barrier_values(moving_disc(system), p)
    np.testing.assert_allclose(values, moving_disc_loop(traj, P), rtol=1e-12, atol=1e-14)


def test_barrier_values_with_per_sample_params_match_a_loop(run):
    system, _, traj = run
    P = np.random.default_rng(1).standard_normal((len(traj.t), 2))
    values = traj.barrier_values(moving_disc(system), P)
    np.testing.assert_allclose(values, moving_disc_loop(traj, P), rtol=1e-12, atol=1e-14)


def test_barrier_values_reject_a_params_table_of_the_wrong_length(run):
    system, _, traj = run
    with pytest.raises(DimensionError, match=r"\(2,\) or \(151, 2\)"):
        traj.barrier_values(moving_disc(system), np.zeros((traj.n_steps, 2)))


def test_barrier_values_need_params_when_the_barrier_has_some(run):
    system, _, traj = run
    with pytest.raises(DimensionError, match="2 runtime parameter"):
        traj.barrier_values(moving_disc(system))


def test_barrier_values_reject_a_barrier_of_another_state_size(run):
    _, _, traj = run
    other = double_integrator(1)
    barrier = HOCBF(other, lambda x: x[0] - 1.0, [Linear(1.0), Linear(1.0)])
    with pytest.raises(DimensionError, match="2 states, the trajectory has 4"):
        traj.barrier_values(barrier)


def test_a_trajectory_equals_itself_and_its_copy(run):
    _, _, traj = run
    copy = replace(traj, x=traj.x.copy(), info={k: v.copy() for k, v in traj.info.items()})
    assert traj == copy
    assert traj.equals(copy)


def test_equality_ignores_wall_times_and_metadata(run):
    _, _, traj = run
    other = replace(
        traj,
        info={**traj.info, "solve_s": traj.info["solve_s"] * 2},
        metadata={**traj.metadata, "wall_s": -1.0},
    )
    assert traj == other
    assert not traj.equals(other, metadata=True)


def test_a_perturbed_state_is_equal_only_within_atol(run):
    _, _, traj = run
    x = traj.x.copy()
    x[5, 1] += 1e-9
    other = replace(traj, x=x)
    assert traj != other
    assert not traj.equals(other, atol=1e-10)
    assert traj.equals(other, atol=1e-8)


def test_a_changed_status_makes_trajectories_differ(run):
    _, _, traj = run
    status = traj.status.copy()
    status[3] = QPStatus.FAILED if status[3] is not QPStatus.FAILED else QPStatus.OPTIMAL
    assert traj != replace(traj, status=status)


def test_a_missing_info_key_makes_trajectories_differ(run):
    _, _, traj = run
    info = dict(traj.info)
    info.pop("b")
    assert traj != replace(traj, info=info)


def test_comparing_with_another_type_is_false_not_an_error(run):
    _, _, traj = run
    assert (traj == 3) is False
    assert traj.equals("trajectory") is False
