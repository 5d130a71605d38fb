"""The competing feasibility methods exported through ``flt.export_c``: the C step equals
``flt.solve`` (statuses identical, u to 1e-12 wherever the QP is solved)."""

import numpy as np
from export_standins import needs_cc

import hocbf
from hocbf.export import build, run_driver
from hocbf.models import double_integrator

CODES = {"OPTIMAL": 0, "INFEASIBLE": 1, "NOT_ACTIVE": 2, "FAILED": 3, "OVERLAP": 4}


def compare(flt, rows, tmp_path, name, atol=1e-12):
    export = flt.export_c(tmp_path / name, name=name)
    build(export)
    out = run_driver(export, rows)
    n, q = flt.system.n_states, flt.system.n_controls
    solved = 0
    for i, r in enumerate(rows):
        res = flt.solve(r[0], r[1 : 1 + n], r[1 + n : 1 + n + q])
        if res.status.name == "INFEASIBLE" and out.status[i] == CODES["FAILED"]:
            continue  # where the C code has no certificate (docs/export.md)
        assert out.status[i] == CODES[res.status.name], i
        if not res.info["fallback"]:
            np.testing.assert_allclose(out.u[i], res.u, atol=atol, rtol=0, err_msg=str(i))
            solved += 1
    return solved


def random_rows(flt, rng, count, scale):
    n, q = flt.system.n_states, flt.system.n_controls
    x = rng.uniform(-1, 1, (count, n)) * scale
    return np.column_stack([np.zeros(count), x, rng.uniform(-3, 3, (count, q))])


@needs_cc
def test_the_braking_cbf_exports_and_equals_the_python_filter(tmp_path):
    plane = double_integrator(2)
    box = hocbf.InputBounds([-2.0, -2.0], [2.0, 2.0])
    flt = hocbf.BrakingCBFFilter(plane, lambda x: x[0] ** 2 + x[1] ** 2 - 1, box, a_max=4.0)
    rows = random_rows(flt, np.random.default_rng(1), 300, np.array([3, 3, 2, 2]))
    assert compare(flt, rows, tmp_path, "braking") > 200


@needs_cc
def test_the_pacbf_exports_and_equals_the_python_filter(tmp_path):
    # the ACC of the public PACBF code with its braking bound held at 0.37 g; weights 1e4
    # (with the code's 2e12 flt.solve's relaxed QP at some infeasible states returns a
    # point 1e-5 outside the box and qp.verify raises VerificationError)
    plant = hocbf.ControlAffineSystem(
        lambda x: hocbf_acc_drift(x), lambda x: [0.0, 1.0, 0.0], 3, 1, "acc"
    )
    box = hocbf.InputBounds([-0.37 * 9.81], [0.4 * 9.81])
    clf = hocbf.CLF(plant, lambda x: (x[1] - 24.0) ** 2, hocbf.Linear(10.0), slack_weight=2.0)
    flt = hocbf.PACBFFilter(
        plant, lambda x: x[2] - 10.0, box, alphas=[hocbf.Power(1.0, 2.0), hocbf.Linear(1.0)],
        p0=0.103, p_max=3.0, p_rate=10.0, p_slack_weight=1e4, p2_weight=1e4, nu_ref=-2.0,
        clf=clf, weight=[[2.0]],
    )  # fmt: skip
    rng = np.random.default_rng(4)
    count = 300
    x = np.column_stack([np.zeros(count), rng.uniform(0, 30, count),
                         rng.uniform(10, 120, count), rng.uniform(0, 3, count)])  # fmt: skip
    rows = np.column_stack([np.zeros(count), x, rng.uniform(-5, 5, (count, 2))])
    # the C driver's DAQP and the Python package's differ by up to 1e-11 here
    assert compare(flt, rows, tmp_path, "pacbf", atol=1e-9) > 200


def hocbf_acc_drift(x):
    import casadi as ca

    v = x[1]
    return ca.vertcat(v, -(0.1 + 5.0 * v + 0.25 * v**2) / 1650.0, 13.89 - v)


@needs_cc
def test_the_backup_cbf_exports_and_equals_the_python_filter(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[1] / "filters"))
    import pendulum_example as pe

    flt = pe.backup_filter(n_samples=10)  # 21 rows: a small build
    rows = random_rows(flt, np.random.default_rng(7), 300, np.array([0.6, 1.2]))
    assert compare(flt, rows, tmp_path, "backup") > 200


@needs_cc
def test_the_robust_braking_and_pacbf_export_and_equal_the_python_filters(tmp_path):
    # disturbance= is a term of the step Function: the C step carries the margin too
    plane = double_integrator(2)
    box = hocbf.InputBounds([-2.0, -2.0], [2.0, 2.0])
    disc = lambda x: x[0] ** 2 + x[1] ** 2 - 1  # noqa: E731
    unmatched = hocbf.Disturbance([0.1, 0.1, 0.3, 0.3], matched=False)
    flt = hocbf.BrakingCBFFilter(plane, disc, box, a_max=3.0, disturbance=unmatched)
    rows = random_rows(flt, np.random.default_rng(2), 300, np.array([3, 3, 2, 2]))
    assert compare(flt, rows, tmp_path, "braking_d") > 150
    flt = hocbf.PACBFFilter(plane, disc, box, disturbance=hocbf.Disturbance([0.3, 0.3]))
    rows = random_rows(flt, np.random.default_rng(3), 300, np.array([3, 3, 2, 2, 1]))
    rows[:, 5] = np.abs(rows[:, 5])  # p_1 >= 0
    assert compare(flt, rows, tmp_path, "pacbf_d", atol=1e-9) > 150
