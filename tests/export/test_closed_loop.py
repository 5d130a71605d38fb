"""Along the case-1 closed loop (PID, QP (55), 1 kHz) the exported stand-in gives the
Python stand-in's u and status at every step, including where the filter acts."""

from __future__ import annotations

import numpy as np
from export_standins import needs_cc, reference_rows

import hocbf
from hocbf.export import run_driver
from hocbf.paper.scenarios import get_scenario

pytestmark = needs_cc


def test_case1_closed_loop_states_match_step_by_step(arm_export):
    standin, export = arm_export
    scenario = get_scenario("case1")
    traj = hocbf.simulate(
        scenario.arm.system,
        scenario.controller(),
        safety_filter=scenario.safety_filter("proposed"),
        x0=scenario.x0,
        dt=1e-3,
        duration=4.0,
    )
    rows = np.column_stack([traj.t[: len(traj.u)], traj.x[: len(traj.u)], traj.u_nom])
    result = run_driver(export, rows)
    u_ref, codes = reference_rows(standin, rows)
    np.testing.assert_array_equal(result.status, codes)
    ok = codes == 0
    np.testing.assert_allclose(result.u[ok], u_ref[ok], rtol=0, atol=1e-12)
    # the sample includes the approach to the obstacle, where the QP changes u_nom
    acted = np.abs(result.u - np.clip(traj.u_nom, -5.0, 5.0)).max(axis=1) > 1e-3
    assert acted.sum() > 100
