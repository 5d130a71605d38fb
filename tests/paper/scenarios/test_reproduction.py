"""Regression numbers of the paper's cases (measured with `hocbf reproduce`)."""

import pytest

from hocbf.paper.scenarios import get_scenario, run

# scenario, method: (min b_i [m^2], certified-infeasible QPs)
PINNED = {
    ("case1", "proposed"): ([0.001784], 0),
    ("case1", "no_feasibility_constraint"): ([0.001100], 0),
    ("case1", "unfiltered"): ([-0.009987], 0),
    ("case2", "proposed"): ([0.008024, 0.013187], 0),
    ("case2", "no_feasibility_constraint"): ([0.004294, 0.011383], 0),
}


@pytest.mark.parametrize("scenario, method", sorted(PINNED))
def test_headline_numbers(scenario, method):
    min_b, infeasible = PINNED[scenario, method]
    m = run(get_scenario(scenario), method).metrics
    assert m["min_b"] == pytest.approx(min_b, abs=2e-5)
    assert m["infeasible_qps"] == infeasible


def test_stress_variant_makes_the_baseline_infeasible_and_not_the_proposed():
    sc = get_scenario("stress_moving_start_ae5")
    base = run(sc, "no_feasibility_constraint").metrics
    prop = run(sc, "proposed").metrics
    assert base["infeasible_qps"] == pytest.approx(59, abs=2)
    assert prop["infeasible_qps"] == 0
    assert min(prop["min_b"]) > 0


def test_unknown_scenario_lists_valid_names():
    with pytest.raises(ValueError, match=r"unknown scenario 'case9'; valid names: \['bounds_"):
        get_scenario("case9")


def test_unknown_method_lists_valid_methods():
    with pytest.raises(ValueError, match="valid methods"):
        get_scenario("case1").safety_filter("magic")
