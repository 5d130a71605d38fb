"""The exported driver gives the Python semantics' u and statuses on random states."""

from __future__ import annotations

import numpy as np
from conftest import arm_rows, di_rows, needs_cc
from export_standins import reference_rows

from hocbf.export import run_driver

pytestmark = needs_cc


def _compare(standin, export, rows):
    result = run_driver(export, rows)
    u_ref, codes = reference_rows(standin, rows)
    np.testing.assert_array_equal(result.status, codes)
    applied = np.isin(codes, [0, 2])  # OPTIMAL, NOT_ACTIVE: u is the QP's or u_pass
    np.testing.assert_allclose(result.u[applied], u_ref[applied], rtol=0, atol=1e-12)
    return codes


def test_double_integrator_matches_python_on_10000_states(di_export):
    codes = _compare(*di_export, di_rows(10_000))
    # the sample exercises every branch it can reach: optimal, infeasible, not active
    assert {0, 1, 2} <= set(codes.tolist())


def test_arm_qp55_matches_python_on_10000_states(arm_export):
    codes = _compare(*arm_export, arm_rows(10_000))
    assert {0, 1} <= set(codes.tolist())
