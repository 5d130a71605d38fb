"""The authority sweep (studies/authority.py) and its tables."""

import math

import pytest

from hocbf.paper import authority
from hocbf.paper.authority import Cell, cells, requirement, run_authority
from hocbf.paper.authority_report import summary_markdown


def test_grid_spans_ratios_below_one_to_above_ten():
    grid = cells()
    ratios = {c.ratio for c in grid}
    assert min(ratios) < 1 < 10 < max(ratios)
    assert {c.system for c in grid} == {"arm", "point_mass"}
    with pytest.raises(ValueError, match="unknown system"):
        cells(systems=["cart"])


def test_bound_is_the_ratio_times_the_row_requirement_and_every_method_is_recorded():
    cell = Cell("point_mass", 0.5, 2.0, 2e-2)
    methods = {"point_mass": ("proposed", "proposed_exact_k_F", "no_feasibility_constraint")}
    records, _ = run_authority([cell], workers=1, methods=methods)
    assert [r.method for r in records] == list(methods["point_mass"])
    req = requirement(cell)
    for r in records:
        assert r.requirement == pytest.approx(req) and r.u_max == pytest.approx(0.5 * req)
        assert 0 <= r.infeasible_steps <= r.n_steps and r.max_input_jump <= 2 * r.u_max + 1e-9
        assert r.intervention >= 0
    assert math.isnan(records[2].k_F_max) and records[0].k_F_max >= 1.0
    text = summary_markdown(records, 1.0)
    assert "proposed_exact_k_F" in text and "Wilson" in text


def test_methods_cover_paper_variants_and_baselines_on_both_systems():
    for system, ms in authority.METHODS.items():
        assert "proposed" in ms and "proposed_exact_k_F" in ms and "slack" in ms, system
    assert "proposed_row_b_F" in authority.ARM_METHODS
    assert "proposed_energy_row_b_F" in authority.POINT_MASS_METHODS


def test_cli_names_an_unknown_method_of_the_authority_sweep(tmp_path, capsys):
    from hocbf.cli import main

    assert (
        main(["stress", "--sweep", "authority", "--methods", "nope", "--out", str(tmp_path)]) == 2
    )
    assert "unknown method(s) ['nope']" in capsys.readouterr().err
