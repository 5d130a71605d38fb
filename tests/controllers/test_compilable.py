"""Compilable: a CasADi law runs in simulate and rollout alike, with a stable cache key."""

import casadi as ca
import numpy as np
import pytest

from hocbf import (
    HOCBF,
    CompilableController,
    DimensionError,
    HOCBFFilter,
    InputBounds,
    Linear,
    rollout,
    simulate,
)
from hocbf.controllers import Compilable
from hocbf.models.double_integrator import disc_obstacle, double_integrator

GOAL = np.array([2.0, 0.0])


def go_to_goal(t, x):
    return ca.fmin(ca.fmax(4.0 * (ca.DM(GOAL) - x[:2]) - 3.0 * x[2:], -1.0), 1.0)


def numeric_go_to_goal(x):
    return np.clip(4.0 * (GOAL - x[:2]) - 3.0 * x[2:], -1.0, 1.0)


@pytest.fixture(scope="module")
def plant():
    system = double_integrator(2)
    barrier = HOCBF(system, disc_obstacle((1.0, 0.05), 0.3), [Linear(2.0), Linear(2.0)])
    flt = HOCBFFilter(system, barrier, InputBounds([-1.0, -1.0], [1.0, 1.0]), compile="vm")
    return system, flt


def test_it_satisfies_the_compilable_controller_protocol():
    assert isinstance(Compilable(go_to_goal, 4, 2), CompilableController)


def test_the_numeric_call_equals_the_law_written_in_numpy():
    ctrl = Compilable(go_to_goal, 4, 2)
    rng = np.random.default_rng(0)
    for x in rng.normal(0.0, 2.0, (50, 4)):
        np.testing.assert_allclose(ctrl(0.3, x), numeric_go_to_goal(x), rtol=0, atol=1e-15)


def test_rollout_of_a_filtered_loop_equals_simulate(plant):
    system, flt = plant
    ctrl = Compilable(go_to_goal, 4, 2)
    kwargs = dict(x0=[0.0, 0.0, 0.0, 0.0], dt=0.01, duration=3.0)
    ref = simulate(system, ctrl, flt, **kwargs)
    fast = rollout(system, ctrl, flt, compile="vm", **kwargs)
    assert fast.metadata["rollout"]["python_steps"] < fast.n_steps  # the law ran compiled
    # the compiled path names its solver in solver_reason; every other record is the same
    assert fast.equals(ref, atol=1e-9, ignore=("solve_s", "solver_reason"))
    assert np.min(ref.barrier_values(flt.barriers[0])) > -1e-9  # and the loop was safe


def test_a_law_of_time_gets_t_through_the_schedule(plant):
    system, flt = plant

    def sway(t, x):
        return ca.vertcat(ca.sin(2.0 * t) - x[2], -x[3])

    ctrl = Compilable(sway, 4, 2)
    kwargs = dict(x0=[-1.0, 1.0, 0.0, 0.0], dt=0.01, duration=2.0)
    ref = simulate(system, ctrl, None, **kwargs)
    np.testing.assert_allclose(ref.u_nom[:, 0], np.sin(2.0 * ref.t[:-1]) - ref.x[:-1, 2])
    assert rollout(system, ctrl, None, compile="vm", **kwargs).equals(ref, atol=1e-12)


def test_a_reference_table_is_interpolated_linearly_in_both_paths(plant):
    system, _ = plant
    times, values = [0.0, 1.0, 2.0], [[0.0, 0.0], [1.0, -1.0], [1.0, 0.5]]

    def track(t, x, r):
        return 3.0 * (r - x[:2]) - 2.0 * x[2:]

    ctrl = Compilable(track, 4, 2, reference=(times, values))
    np.testing.assert_allclose(
        ctrl.reference_at(np.array([0.5, 1.5, 3.0])), [[0.5, -0.5], [1.0, -0.25], [1.0, 0.5]]
    )
    kwargs = dict(x0=[0.0, 0.0, 0.0, 0.0], dt=0.01, duration=2.5)
    ref = simulate(system, ctrl, None, **kwargs)
    assert rollout(system, ctrl, None, compile="vm", **kwargs).equals(ref, atol=1e-12)


def test_a_callable_reference_gives_the_same_schedule_as_the_equivalent_table():
    t = np.linspace(0.0, 2.0, 21)
    table = Compilable(lambda t, x, r: r - x[:1], 2, 1, reference=([0.0, 2.0], [0.0, 4.0]))
    plain = Compilable(lambda t, x, r: r - x[:1], 2, 1, reference=lambda t: [2.0 * t])
    np.testing.assert_allclose(plain.schedule(t), table.schedule(t), atol=1e-15)
    assert plain.schedule(t).shape == (21, 2)


def test_identical_controllers_have_equal_cache_keys_and_different_laws_do_not():
    a, b = Compilable(go_to_goal, 4, 2), Compilable(go_to_goal, 4, 2)
    other = Compilable(lambda t, x: -x[2:], 4, 2)
    assert a is not b and a.cache_key() == b.cache_key()
    assert hash(a.cache_key()) == hash(b.cache_key())
    assert a.cache_key() != other.cache_key()


def test_cache_keys_differ_for_different_reference_tables():
    law = lambda t, x, r: r - x[:1]  # noqa: E731
    a = Compilable(law, 2, 1, reference=([0.0, 1.0], [0.0, 1.0]))
    b = Compilable(law, 2, 1, reference=([0.0, 1.0], [0.0, 2.0]))
    assert a.cache_key() != b.cache_key()


def test_a_casadi_function_is_accepted_as_the_law():
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 2)
    fn = ca.Function("pd", [t, x], [-2.0 * x[0] - 3.0 * x[1]])
    ctrl = Compilable(fn, 2, 1)
    np.testing.assert_allclose(ctrl(0.0, [1.0, 2.0]), [-8.0])


def test_a_law_of_the_wrong_size_is_a_dimension_error():
    with pytest.raises(DimensionError, match="returned 1 input.*n_controls=2"):
        Compilable(lambda t, x: x[0], 4, 2)


def test_a_law_using_a_foreign_symbol_is_rejected():
    k = ca.SX.sym("k")
    with pytest.raises(ValueError, match=r"depend only on \(t, x, r\)"):
        Compilable(lambda t, x: k * x[0], 2, 1)


def test_a_law_returning_numpy_is_rejected():
    with pytest.raises(TypeError, match="CasADi expression"):
        Compilable(lambda t, x: np.array(["a"]), 2, 1)


def test_a_reference_table_with_unordered_times_is_rejected():
    with pytest.raises(ValueError, match="strictly increasing"):
        Compilable(lambda t, x, r: r, 2, 1, reference=([1.0, 0.0], [0.0, 1.0]))
