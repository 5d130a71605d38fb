"""`hocbf bench --quick` runs end to end and writes the documented JSON (speeds unchecked)."""

import json
import math

from hocbf.bench.cases import CASES
from hocbf.bench.scale import scale_slopes
from hocbf.cli import main

ROW_KEYS = {"problem", "problem_key", "filter", "implementation", "median_us", "p99_us", "build_s"}


def test_quick_bench_writes_every_section(tmp_path, capsys):
    path = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--json", str(path)]) == 0
    result = json.loads(path.read_text())
    assert set(result) >= {
        "machine",
        "command",
        "cases",
        "skipped",
        "targets",
        "rollout",
        "rollout_cost",
        "reproduce",
        "memory",
        "scaling",
        "total_s",
    }
    assert {"cpu", "cores", "python", "casadi", "daqp"} <= set(result["machine"])
    # every case either ran or says why not
    assert len(result["cases"]) + len(result["skipped"]) == len(CASES)
    for row in result["cases"]:
        assert set(row) >= ROW_KEYS
        assert 0 < row["median_us"] <= row["p99_us"]
        if row["implementation"] != "hocbf":
            assert row["ratio"] > 0
    filters = {(r["problem_key"], r["filter"]) for r in result["cases"]}
    assert {("arm1", "feasibility"), ("arm2", "type2"), ("di1", "plain")} <= filters
    # the reference implementations solve the same QPs: same inputs where both solved
    for row in result["cases"]:
        if "max_abs_du" in row and row["max_abs_du"] == row["max_abs_du"]:
            assert row["max_abs_du"] < 1e-4, row
    assert {t["statistic"] for t in result["targets"]} == {
        "median_us", "p99_us", "per_step_us", "fixed_us", "cpu_fixed_us"
    }  # fmt: skip
    lines = result["rollout_cost"]["lines"]
    assert [r["steps"] for r in lines] == [[10, 50, 100]] * 2
    # a line fitted through three noisy timings: its slope is reported, not judged here
    for r in lines:
        assert r["jit"] and r["python_steps"] == 0 and math.isfinite(r["per_step_us"])
    assert result["rollout_cost"]["case1"]["outside_loop_us"] > 0
    assert "skipped" in result["reproduce"]
    assert result["memory"]["steps"] == 1000 and result["memory"]["peak_rss_mb"] > 0
    assert [r["rows"] for r in result["scaling"]["rows"]] == [1, 3]
    shared = [(r["filter"], r["barriers"]) for r in result["scaling"]["barriers"]]
    assert shared == [("plain", 4), ("feasibility", 4), ("plain", 8), ("feasibility", 8)]
    assert all(
        r["instructions"] > 0 and r["daqp_median_us"] > 0 for r in result["scaling"]["barriers"]
    )
    # the Panda rows: each beside daqp.solve on the same QPs, QP (55) also exported
    panda = {r["filter"]: r for r in result["robots"] if "error" not in r}
    for row in panda.values():
        assert row["daqp_median_us"] > 0 and row["daqp_ratio"] > 0
    if "QP (55)" in panda:
        export = panda["QP (55)"]["export"]
        assert "error" in export or export["export_median_ns"] > 0
        assert any(t["case"].startswith("panda7 QP (55)") for t in result["targets"])
    simulated = [r for r in result["scaling"]["horizon"] if r["loop"] == "hocbf.simulate"]
    assert [r["steps"] for r in simulated] == [200, 500]
    out = capsys.readouterr().out
    assert "targets:" in out and "x hocbf" in out and "rollout fixed cost per call" in out


def test_scale_slopes_read_linear_and_quadratic_growth():
    # a cold start growing as N, instructions as N^2, a step cost 2 + N/8 us over daqp's 2
    rows = [{"filter": "feasibility", "barriers": n, "cold_cpu_s": 0.1 * n,
             "instructions": 3 * n * n, "median_us": 4.0 + n / 8, "daqp_median_us": 4.0}
            for n in (16, 32, 64, 256)]  # fmt: skip
    rows.append({**rows[0], "barriers": 4, "cold_cpu_s": 100.0})  # below n_min: not fitted
    slopes = scale_slopes(rows)["feasibility"]
    assert abs(slopes["cold_cpu_s"] - 1) < 1e-9
    assert abs(slopes["instructions"] - 2) < 1e-9
    assert abs(slopes["step_over_daqp_us"] - 1) < 1e-9


def test_a_target_line_reads_compile_targets_in_seconds_and_steps_in_us():
    from hocbf.bench.report import target_line

    cold = {"case": "QP (20), 256 discs: cold start", "statistic": "cold_cpu_s",
            "value_s": 31.0, "limit_s": 30.0, "met": False}  # fmt: skip
    step = {"case": "arm", "statistic": "median_us", "value_us": 1.0, "limit_us": 2.0, "met": True}
    assert target_line(cold).endswith("cold_cpu_s = 31.0 s (target < 30.0 s): MISSED by 1.0 s")
    assert target_line(step) == "arm: median_us = 1.0 us (target < 2.0 us): met"
