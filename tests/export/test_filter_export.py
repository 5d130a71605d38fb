"""export_filter reads a filter's step Function, bounds, settings and diagnostics."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from export_standins import (
    arm_qp55,
    arm_rows,
    di_rows,
    double_integrator,
    needs_cc,
    reference_rows,
    reference_step,
)

from hocbf import InputBounds
from hocbf.export import Export, ExportError, export_filter, run_driver, time_filter_export
from hocbf.paper.scenarios.arm import time_varying_bound, time_varying_bound_rate


def _filter(standin, **extra):
    def solve(t, x, u_nom, params=None):
        row = np.concatenate([[t], x, u_nom, [] if params is None else params])
        return reference_step(standin, row)

    return SimpleNamespace(
        step_function=standin.step,
        bounds=InputBounds(standin.lower, standin.upper),
        settings={"k": standin.settings_values[:2], "activation": standin.settings_values[2]}
        if standin.n_settings
        else None,
        diagnostics={name: (where, "scalar") for name, where in standin.diag_names.items()},
        solve=solve,
        **extra,
    )


@needs_cc
def test_export_filter_matches_python(tmp_path):
    standin = double_integrator()
    export = export_filter(_filter(standin), tmp_path, "flt")
    header = (tmp_path / "flt.h").read_text()
    assert "FLT_DIAG_PSI1_OFFSET 1" in header
    from hocbf.export import build

    build(export)
    rows = di_rows(1000, seed=18)
    _, codes = reference_rows(standin, rows)
    np.testing.assert_array_equal(run_driver(Export.load(tmp_path), rows).status, codes)


def test_time_varying_bounds_warn_and_start_at_t0(tmp_path):
    standin = arm_qp55()
    flt = _filter(standin)
    flt.bounds = InputBounds.time_varying(time_varying_bound, time_varying_bound_rate)
    with pytest.warns(UserWarning, match="set_bounds"):
        export_filter(flt, tmp_path, "tv")
    source = (tmp_path / "tv.c").read_text()
    assert "default_upper[3] = {5.0, 5.0, 5.0}" in source  # u_max(0) = 3.5 + 1.5


def test_settings_of_the_wrong_size_are_refused(tmp_path):
    flt = _filter(double_integrator())
    flt.settings = [1.0]
    with pytest.raises(ExportError, match="settings hold 1 values, the step takes 3"):
        export_filter(flt, tmp_path, "flt")


@needs_cc
def test_time_filter_export_times_both_paths():
    standin = arm_qp55()
    timing = time_filter_export(_filter(standin), arm_rows(200, seed=19), repeat=5)
    assert timing["rows"] == 200 and timing["code_bytes"] > 10_000
    assert 0 < timing["export_median_ns"] <= timing["export_p99_ns"]
    assert timing["python_median_ns"] > timing["export_median_ns"]
