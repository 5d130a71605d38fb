"""The issue-14 variants as named methods of the arm and point-mass scenarios."""

import dataclasses

import numpy as np
import pytest

from hocbf.paper.reproduce import scenario_methods
from hocbf.paper.scenarios import get_scenario, run
from hocbf.paper.scenarios.arm import BASELINE_METHODS, METHODS, VARIANT_METHODS
from hocbf.paper.scenarios.point_mass import EXAMPLE
from hocbf.paper.scenarios.point_mass import METHODS as PM_METHODS


def test_variants_are_methods_beside_the_paper_and_baselines():
    assert METHODS[:4] == ("proposed", "proposed_eq54", "no_feasibility_constraint", "unfiltered")
    assert set(VARIANT_METHODS) <= set(METHODS) and set(BASELINE_METHODS) <= set(METHODS)
    want = {"proposed_exact_k_F", "proposed_smooth_b_F", "proposed_energy_row_b_F"}
    assert want <= set(PM_METHODS)


def test_reproduce_runs_the_variants_on_the_baseline_scenarios_only():
    assert set(VARIANT_METHODS) <= set(scenario_methods("case1"))
    assert not set(VARIANT_METHODS) & set(scenario_methods("bounds_umin3"))


@pytest.mark.parametrize(
    ("method", "attr", "value"),
    [
        ("proposed", "k_F_method", "paper"),
        ("proposed_exact_k_F", "k_F_method", "exact"),
    ],
)
def test_arm_method_builds_the_named_gain_rule(method, attr, value):
    flt = get_scenario("case1").safety_filter(method)
    assert getattr(flt, attr) == value


def test_arm_variant_sources_of_b_F():
    sc = get_scenario("case1")
    assert sc.safety_filter("proposed").barrier.b_F_from == "energy"
    assert sc.safety_filter("proposed_row_b_F").barrier.b_F_from == "row"
    assert sc.safety_filter("proposed_smooth_b_F").feasibility.smooth_eps > 0
    assert sc.safety_filter("proposed").feasibility.smooth_eps is None


def test_row_b_F_runs_the_stress_start_without_infeasible_qps():
    short = dataclasses.replace(get_scenario("stress_moving_start_ae5"), duration=0.3, compile="vm")
    paper = run(short, "fixed_k_F").metrics
    row = run(short, "proposed_row_b_F").metrics
    assert paper["infeasible_qps"] > 0 and row["infeasible_qps"] == 0


def test_point_mass_variants_run():
    short = dataclasses.replace(EXAMPLE, duration=0.2, compile="vm")
    from hocbf.paper.scenarios.point_mass import run_point_mass

    for method in ("proposed_exact_k_F", "proposed_smooth_b_F", "proposed_energy_row_b_F"):
        m = run_point_mass(short, method).metrics
        assert m["n_steps"] == 100 and np.isfinite(m["min_b"]).all()
