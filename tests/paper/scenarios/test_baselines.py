"""The ablation baselines run in the arm scenarios and report their own diagnostics."""

import dataclasses

import numpy as np
import pytest

from hocbf.paper.reproduce import scenario_methods
from hocbf.paper.scenarios import get_scenario, run
from hocbf.paper.scenarios.arm import BASELINE_METHODS

# 0.3 s of the stress variant covers the steps (about 0.2-0.26 s) where QP (13) is infeasible
STRESS = dataclasses.replace(get_scenario("stress_moving_start_ae5"), duration=0.3)


def test_slack_never_infeasible_and_counts_its_relaxed_steps():
    m = run(STRESS, "slack").metrics
    assert m["infeasible_qps"] == 0 and m["fallback_steps"] == 0
    assert m["relaxed_steps"] > 0 and m["max_slack"] > 0
    assert m["omega_min"] is None and m["k_F_min"] is None


def test_optimal_decay_raises_omega_where_the_box_binds():
    m = run(STRESS, "optimal_decay").metrics
    assert m["infeasible_qps"] == 0
    assert m["omega_min"] >= 0.0 and m["omega_max"] > 1.0
    assert m["max_slack"] is None and m["relaxed_steps"] is None


def test_fixed_k_F_keeps_k_F0_and_loses_feasibility_the_proposed_keeps():
    fixed = run(STRESS, "fixed_k_F").metrics
    proposed = run(STRESS, "proposed").metrics
    k_F0 = STRESS.barriers[0].k_F0
    assert fixed["k_F_min"] == fixed["k_F_max"] == k_F0
    assert fixed["infeasible_qps"] > 0 and proposed["infeasible_qps"] == 0


@pytest.mark.parametrize("method", ["slack", "optimal_decay"])
def test_two_obstacles_give_one_diagnostic_per_barrier(method):
    short = dataclasses.replace(get_scenario("case2"), duration=0.05)
    info = run(short, method).trajectory.info
    key = "slack" if method == "slack" else "omega"
    assert info[key].shape == (50, 2) and np.isfinite(info[key]).all()


def test_reproduce_runs_the_baselines_on_the_cases_and_stress_variants_only():
    for name in ("case1", "case2", "stress_moving_start", "stress_moving_start_ae5"):
        assert set(BASELINE_METHODS) <= set(scenario_methods(name))
    assert not set(BASELINE_METHODS) & set(scenario_methods("bounds_umin3"))
