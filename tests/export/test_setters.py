"""A C program using the export's API directly: time-varying bounds and live settings set
through the setters give the Python semantics evaluated at those bounds and settings."""

from __future__ import annotations

import subprocess

import numpy as np
from export_standins import di_rows, double_integrator, needs_cc, reference_rows

pytestmark = needs_cc

PROGRAM = r"""
#include <stdio.h>
#include "di_filter.h"
int main(void) {
    static di_filter_workspace ws;
    if (di_filter_init(&ws) != 0) return 3;
    double row[10], u[2];
    const double lo[2] = {-1.5, -1.0}, hi[2] = {1.0, 1.5}, rate[2] = {0.0, 0.0};
    const double settings[3] = {2.0, 5.0, 3.0};
    di_filter_set_bounds(&ws, lo, hi, rate, rate);
    di_filter_set_settings(&ws, settings);
    while (fread(row, sizeof(double), 10, stdin) == 10) {
        int status;
        if (di_filter_step(&ws, row[0], row + 1, row + 5, row + 7, u, &status) != 0) return 4;
        printf("%.17g %.17g %d\n", u[0], u[1], status);
    }
    di_filter_free(&ws);
    return 0;
}
"""


def test_setters_change_bounds_and_settings(di_export, tmp_path):
    _, export = di_export
    source = tmp_path / "use.c"
    source.write_text(PROGRAM)
    daqp = export.daqp
    exe = tmp_path / "use"
    subprocess.run(
        [
            "cc",
            "-O2",
            f"-I{export.directory}",
            f"-I{daqp.include_dir}",
            str(source),
            str(export.directory / "libdi_filter.a"),
            str(daqp.library),
            "-lm",
            "-o",
            str(exe),
        ],
        check=True,
    )
    rows = di_rows(2000, seed=15)
    proc = subprocess.run([str(exe)], input=rows.astype("<f8").tobytes(), capture_output=True)
    assert proc.returncode == 0
    out = np.array([line.split() for line in proc.stdout.decode().splitlines()], dtype=float)

    standin = double_integrator()
    standin.lower, standin.upper = np.array([-1.5, -1.0]), np.array([1.0, 1.5])
    standin.settings_values = np.array([2.0, 5.0, 3.0])
    u_ref, codes = reference_rows(standin, rows)
    np.testing.assert_array_equal(out[:, 2].astype(int), codes)
    applied = np.isin(codes, [0, 2])
    np.testing.assert_allclose(out[applied, :2], u_ref[applied], rtol=0, atol=1e-12)
    # and the exported defaults would have given other answers on these rows
    default_u, _ = reference_rows(double_integrator(), rows)
    assert not np.allclose(default_u[applied], u_ref[applied], equal_nan=True)
