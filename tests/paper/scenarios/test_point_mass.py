"""The point-mass family: its dynamics and barriers against closed forms, and its methods."""

import dataclasses

import numpy as np
import pytest

from hocbf.filters.feasibility_filter import FeasibilityGuaranteedFilter
from hocbf.filters.hocbf_filter import HOCBFFilter
from hocbf.filters.type2_filter import Type2Filter
from hocbf.paper.scenarios.arm import BarrierParams
from hocbf.paper.scenarios.point_mass import EXAMPLE, METHODS, GoalPD, run_point_mass
from hocbf.paper.scenarios.run_result import Obstacle

RNG = np.random.default_rng(5)


def test_dynamics_are_the_double_integrator():
    system = EXAMPLE.system
    for _ in range(5):
        x, u = RNG.normal(size=4), RNG.normal(size=2)
        np.testing.assert_allclose(system.dynamics(x, u), [*x[2:], *u], atol=1e-12)


def test_barriers_have_relative_degree_two_and_closed_form_psi1():
    for bar, p in zip(EXAMPLE.position_barriers, EXAMPLE.barriers, strict=True):
        assert bar.relative_degree == 2
        x = RNG.normal(size=4) * 2
        d = x[:2] - np.asarray(p.obstacle.center)
        b = d @ d - p.obstacle.radius**2
        np.testing.assert_allclose(bar.psi(x), [b, 2 * d @ x[2:] + p.k1 * b], rtol=1e-12)


def test_goal_pd_is_saturated_to_the_box():
    pd = GoalPD((10.0, -10.0), kp=1.0, kd=0.5, bounds=EXAMPLE.bounds())
    np.testing.assert_array_equal(pd(0.0, np.array([0.0, 0.0, 0.1, 0.0])), [1.0, -1.0])


def test_methods_build_their_filters():
    assert set(METHODS) >= {"proposed", "no_feasibility_constraint", "unfiltered"}
    assert isinstance(EXAMPLE.safety_filter("proposed"), Type2Filter)
    assert isinstance(EXAMPLE.safety_filter("no_feasibility_constraint"), HOCBFFilter)
    assert EXAMPLE.safety_filter("unfiltered") is None
    one = dataclasses.replace(EXAMPLE, barriers=EXAMPLE.barriers[:1])
    assert isinstance(one.safety_filter("proposed"), FeasibilityGuaranteedFilter)


def test_unknown_method_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown method 'magic'; valid methods: \['proposed'"):
        EXAMPLE.safety_filter("magic")


def test_a_start_inside_an_obstacle_is_an_error_naming_it():
    inside = BarrierParams(Obstacle((0.1, 0.0), 0.3), 3.0, 3.0, 0.2, 1.0)
    with pytest.raises(ValueError, match="inside obstacle 2"):
        dataclasses.replace(EXAMPLE, barriers=(EXAMPLE.barriers[0], inside))


def test_proposed_keeps_the_first_disc_that_the_pd_drives_through():
    # 1.6 s: the unfiltered mass passes through disc 1 (x = 2 m) at about 1.1 s
    short = dataclasses.replace(EXAMPLE, duration=1.6)
    unfiltered = run_point_mass(short, "unfiltered")
    proposed = run_point_mass(short, "proposed")
    assert unfiltered.metrics["min_b"][0] < -0.1
    assert proposed.metrics["infeasible_qps"] == 0
    assert min(proposed.metrics["min_b"]) > 0
    # min b counts the points between samples too, so it is never above the samples' min
    assert proposed.metrics["min_b"][0] <= proposed.b[:, 0].min()
    assert proposed.ee.shape == (proposed.trajectory.n_steps + 1, 2)


def test_the_arms_activation_switches_on_too_late_at_these_bounds():
    # a_i = 1/2 |v|^2 (eq. 57, gain 1): A_i is entered when braking no longer suffices
    late = dataclasses.replace(EXAMPLE, duration=1.6, activation_gain=1.0)
    result = run_point_mass(late, "proposed")
    assert result.metrics["min_b"][0] < 0
    assert result.metrics["infeasible_qps"] > 0


@pytest.mark.parametrize("method", ["slack", "optimal_decay", "fixed_k_F"])
def test_baseline_methods_run_and_report_their_diagnostics(method):
    result = run_point_mass(dataclasses.replace(EXAMPLE, duration=0.3), method)
    info = result.trajectory.info
    key = {"slack": "slack", "optimal_decay": "omega", "fixed_k_F": "k_F"}[method]
    assert key in info
    if method == "fixed_k_F":  # inactive Type-2 steps have no k_F (NaN); active ones keep k_F0
        k_F = np.asarray(info["k_F"], dtype=float)
        assert np.all(np.isnan(k_F) | np.isin(k_F, [p.k_F0 for p in EXAMPLE.barriers]))
