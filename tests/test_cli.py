"""`hocbf reproduce` end to end on one scenario, and its errors."""

import json

import pytest

from hocbf.cli import main

API_METRICS = {
    "min_b",
    "min_psi1",
    "infeasible_qps",
    "remark2_steps",
    "k_F_min",
    "k_F_max",
    "max_abs_u",
    "rms_tracking_error",
    "wall_s",
    "step_us_median",
}


def test_reproduce_one_scenario_writes_summary_and_figures(tmp_path):
    assert main(["reproduce", "--out", str(tmp_path), "--only", "case1"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) == {"case1"}
    assert set(summary["case1"]) >= {"proposed", "no_feasibility_constraint", "unfiltered"}
    for metrics in summary["case1"].values():
        assert set(metrics) >= API_METRICS
    assert summary["case1"]["unfiltered"]["min_b"][0] < 0 < summary["case1"]["proposed"]["min_b"][0]
    for name in ("paths_case1.png", "inputs_case1.png", "arm_case1.gif", "summary.md"):
        assert (tmp_path / name).stat().st_size > 0
    report = (tmp_path / "summary.md").read_text()
    assert "## The paper's claims against our measurements" in report
    assert "| case1 | proposed |" in report


def test_unknown_scenario_is_a_clear_error(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--only", "case7"]) == 2
    assert "valid names" in capsys.readouterr().err


def test_study_help_names_the_plugin_and_ray_options(capsys):
    with pytest.raises(SystemExit):
        main(["study", "--help"])
    text = capsys.readouterr().out
    assert "--plugin MODULE" in text and "--min-cpus N" in text


def test_study_min_cpus_needs_the_ray_backend(tmp_path, capsys):
    assert main(["study", str(tmp_path / "x.toml"), "--min-cpus", "2"]) == 2
    assert "--min-cpus is for the Ray backend" in capsys.readouterr().err
