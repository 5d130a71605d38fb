"""benchmarks/compare_trees.py: its table and one real measurement in a child Python."""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks import compare_trees as ct

SRC = str(Path(__file__).resolve().parents[1] / "src")


def test_summary_is_the_median_over_rounds_and_the_ratio_this_over_reference():
    rounds = {
        "solve": {
            "this": [{"median_us": v} for v in (3.0, 1.0, 2.0)],
            "reference": [{"median_us": v} for v in (8.0, 4.0, 5.0, 6.0)],
        },
        "study": {
            "this": [{"wall_s": 10.0, "cpu_s": 6.0}, {"error": "failed"}],
            "reference": [{"wall_s": 5.0, "cpu_s": 12.0}],
        },
    }
    table = {r["row"]: r for r in ct.summarise(rounds)}
    assert set(table) == {"solve", "study", "study_cpu"}  # absent measurements: no row
    assert (table["solve"]["this"], table["solve"]["reference"]) == (2.0, 5.5)
    assert table["solve"]["ratio"] == pytest.approx(2.0 / 5.5)
    assert table["study"]["this_rounds"] == [10.0]  # a failed round is left out
    assert table["study"]["ratio"] == 2.0
    assert table["study_cpu"]["ratio"] == 0.5
    text = ct.markdown(list(table.values()))
    assert "| 0.364 |" in text and "| 0.500 |" in text


def test_every_row_reads_a_measurement_that_exists():
    assert {source for source, *_ in ct.ROWS.values()} == {*ct.MEASURES, "study"}


def test_one_measurement_runs_in_a_child_python_on_the_given_tree():
    row = ct.run_measure(SRC, "solve", None, timeout=300)
    assert "error" not in row, row.get("error")
    assert 0.0 < row["median_us"] <= row["p99_us"]
    assert Path(row["hocbf"]).is_relative_to(SRC)
    # a tree without hocbf: an error row, never another hocbf's numbers
    broken = ct.run_measure(str(Path(SRC).parent / "benchmarks"), "solve", None, timeout=60)
    assert "error" in broken and "median_us" not in broken
