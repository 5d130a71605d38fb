"""The exported driver gives the Python semantics' u and statuses on random states."""

from __future__ import annotations

import numpy as np
from export_standins import arm_rows, di_rows, needs_cc, reference_rows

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


def test_arm_type2_matches_python_on_5000_states(tmp_path):
    """QP (60): activation by kinetic energy, vacuous rows, overlap of both sets."""
    from export_standins import arm_type2

    from hocbf.export import build, export_c

    standin = arm_type2()
    export = export_c(standin.step, tmp_path, "type2_filter", **standin.export_kwargs())
    build(export)
    rows = arm_rows(5_000, seed=20)
    rows[:, 4:7] *= 0.6  # slower joints: some states in one set, some in both, some in none
    codes = _compare(standin, export, rows)
    assert {0, 1, 2, 4} <= set(codes.tolist())


def test_arm_with_the_papers_time_varying_bound(arm_export):
    """u_max(t) = 3.5 + 1.5 cos(2 pi t / 5) and its rate, set per step (--bounds)."""
    from hocbf.paper.scenarios.arm import time_varying_bound, time_varying_bound_rate

    standin, export = arm_export
    rows = arm_rows(3000, seed=16)
    bounds = np.array(
        [np.concatenate([*time_varying_bound(t), *time_varying_bound_rate(t)]) for t in rows[:, 0]]
    )
    result = run_driver(export, rows, bounds=bounds)
    u_ref, codes = reference_rows(standin, rows, bounds)
    np.testing.assert_array_equal(result.status, codes)
    ok = codes == 0
    np.testing.assert_allclose(result.u[ok], u_ref[ok], rtol=0, atol=1e-12)
    assert np.all(np.abs(result.u) <= bounds[:, 3:6] + 1e-15)
    # the bound moves: some optimal inputs sit beyond the smallest bound (2 N m)
    assert np.any(np.abs(result.u[ok]) > 2.0 + 1e-9)


def test_single_input_filter(tmp_path):
    """nz = 1, one row: x' = u, b = 1 - x, alpha(b) = 2 b, |u| <= 1."""
    import casadi as ca
    from export_standins import IN_NAMES, OUT_NAMES, StandIn

    from hocbf.export import build, export_c

    t, x, u_nom, lo, hi, dlo, dhi = (ca.SX.sym(n) for n in IN_NAMES[:7])
    p, s = ca.SX.sym("p", 0), ca.SX.sym("s", 0)
    b = 1 - x
    outs = [ca.SX(1.0), -u_nom, ca.SX(-1.0), ca.vertcat(lo, -2 * b), ca.vertcat(hi, ca.inf)]
    outs += [ca.SX(1.0), ca.fmin(ca.fmax(u_nom, lo), hi), ca.vertcat(0.0, 1.0), b]
    step = ca.Function("one", [t, x, u_nom, lo, hi, dlo, dhi, p, s], outs, IN_NAMES, OUT_NAMES)
    standin = StandIn(step, 1, 1, 0, 0, np.zeros(0), np.array([-1.0]), np.array([1.0]))
    export = export_c(step, tmp_path, "one_filter", **standin.export_kwargs())
    build(export)
    rng = np.random.default_rng(17)
    rows = np.column_stack([np.zeros(2000), rng.uniform(-1, 2, 2000), rng.normal(size=2000) * 2])
    result = run_driver(export, rows)
    u_ref, codes = reference_rows(standin, rows)
    np.testing.assert_array_equal(result.status, codes)
    assert {0, 1} <= set(codes.tolist())
    ok = codes == 0
    np.testing.assert_allclose(result.u[ok], u_ref[ok], rtol=0, atol=1e-12)


def test_mx_step_function_exports_the_same(tmp_path, di_export):
    """A step written in MX (here: calling the SX step) exports to the same C results as
    the SX step itself (same DAQP on both sides), with Python's statuses."""
    import casadi as ca

    from hocbf.export import build, export_c

    standin, sx_export = di_export
    sx = standin.step
    args = [ca.MX.sym(sx.name_in(i), sx.size1_in(i)) for i in range(sx.n_in())]
    mx = ca.Function("di_mx", args, sx.call(args))
    export = export_c(mx, tmp_path, "mx_filter", **standin.export_kwargs())
    build(export)
    rows = di_rows(2000, seed=22)
    got, want = run_driver(export, rows), run_driver(sx_export, rows)
    np.testing.assert_array_equal(got.status, want.status)
    np.testing.assert_allclose(got.u, want.u, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got.status, reference_rows(standin, rows)[1])
