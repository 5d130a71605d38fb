"""The exported C (hocbf.runtime's step_outcome.c) answers every row as Python does: the
same status and u equal to round-off, INFEASIBLE rows and their least-violation fallback
included, on QP (55), a Type-2 filter (up to four live rows) and four discs."""

from __future__ import annotations

import os

import casadi as ca
import numpy as np
import pytest
from export_standins import (
    CODES,
    IN_NAMES,
    OUT_NAMES,
    StandIn,
    _finite,
    _symbols,
    arm_qp55,
    arm_rows,
    arm_type2,
    evaluate_rows,
    needs_cc,
    qp_of,
)

from hocbf.export import build, export_c, run_driver
from hocbf.filters.driver import interpret
from hocbf.filters.result import OnInfeasible
from hocbf.qp import QPStatus, solve_qp

pytestmark = needs_cc

# rows per case; the closing run of issue 20 used HOCBF_AGREEMENT_ROWS=10000
ROWS = int(os.environ.get("HOCBF_AGREEMENT_ROWS", "600"))

DISCS = np.array([[0.6, 0.0, 0.4], [-0.5, 0.4, 0.35], [0.1, -0.6, 0.3], [0.0, 0.7, 0.3]])


def four_discs(u_max: float = 1.5) -> StandIn:
    """QP (13) on the double integrator with four disc obstacles: four rows, all live."""
    t, x, u_nom, lo, hi, dlo, dhi, p, s = _symbols(4, 2, 0, 2)
    pos, vel = x[:2], x[2:]
    cols, rhs = [], []
    for cx, cy, r in DISCS:
        d = pos - ca.DM([cx, cy])
        b = ca.dot(d, d) - r**2
        b_dot = 2 * ca.dot(d, vel)
        cols.append(2 * d)
        rhs.append(-(2 * ca.dot(vel, vel) + s[0] * b_dot + s[1] * (b_dot + s[0] * b)))
    At, c = ca.horzcat(*cols), ca.vertcat(*rhs)
    flags = ca.vertcat(0.0, _finite(u_nom, At, c, lo, hi))
    outs = [ca.SX.eye(2), -u_nom, At, ca.vertcat(lo, c), ca.vertcat(hi, *[ca.inf] * 4)]
    outs += [ca.SX(1.0), ca.fmin(ca.fmax(u_nom, lo), hi), flags, ca.SX(0.0)]
    step = ca.Function("discs_step", [t, x, u_nom, lo, hi, dlo, dhi, p, s], outs,
                       IN_NAMES, OUT_NAMES)  # fmt: skip
    return StandIn(step, 4, 2, 0, 2, np.array([2.0, 1.0]), np.full(2, -u_max),
                   np.full(2, u_max), {"zero": slice(0, 1)})  # fmt: skip


def disc_rows(n_rows: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.zeros(n_rows)
    x = np.column_stack([rng.uniform(-1, 1, (n_rows, 2)), rng.normal(size=(n_rows, 2))])
    return np.column_stack([t, x, 3 * rng.normal(size=(n_rows, 2))])


def type2_rows(n_rows: int, seed: int) -> np.ndarray:
    rows = arm_rows(n_rows, seed)
    rows[:, 4:7] *= 2.0  # faster joints: more rows inside both switching sets
    return rows


def python_outcome(standin: StandIn, out: list[np.ndarray]) -> tuple[np.ndarray, int]:
    """u (q,) and QP status code of hocbf.qp's verdict and fallback (filters/driver.py)."""
    qp = qp_of(out)
    info: dict = {}
    z, status = interpret(qp, solve_qp(qp), OnInfeasible.FALLBACK, info)
    return z[: standin.n_controls], CODES[status]


CASES = {"arm_qp55": (arm_qp55, arm_rows), "arm_type2": (arm_type2, type2_rows),
         "four_discs": (four_discs, disc_rows)}  # fmt: skip


@pytest.fixture(scope="module", params=sorted(CASES))
def built(request, tmp_path_factory):
    make, rows = CASES[request.param]
    standin = make()
    folder = tmp_path_factory.mktemp(request.param)
    export = export_c(standin.step, folder, request.param, **standin.export_kwargs())
    build(export)
    return request.param, standin, export, rows


def compare(standin, export, rows):
    """(C statuses, Python statuses, per-row max |du|, live rows) over the QP rows."""
    result = run_driver(export, rows, diag=True)
    outs = evaluate_rows(standin, rows)
    qp_rows = [i for i, o in enumerate(outs) if o[5].item() != 0 and o[7][1].item() != 0]
    c_status = result.qp_status[qp_rows]
    py = [python_outcome(standin, outs[i]) for i in qp_rows]
    py_u = np.array([u for u, _ in py])
    py_status = np.array([s for _, s in py])
    du = np.abs(result.u[qp_rows] - py_u).max(axis=1)
    live = np.array([qp_of(outs[i]).k for i in qp_rows])
    return c_status, py_status, du, live


def test_exported_c_answers_every_row_as_python(built):
    name, standin, export, make_rows = built
    rows = make_rows(ROWS, seed=11)
    c_status, py_status, du, live = compare(standin, export, rows)
    infeasible = py_status == CODES[QPStatus.INFEASIBLE]
    assert infeasible.sum() >= 5, f"{name}: too few INFEASIBLE rows to test the fallback"
    if name != "arm_qp55":  # the LP path: more than two live rows (no closed form)
        assert (infeasible & (live > 2)).sum() >= 5, name
    np.testing.assert_array_equal(c_status, py_status)
    assert du.max() <= 1e-9, (name, du.max(), int(np.argmax(du)))


def test_the_outcome_is_stated_once_in_c():
    """The export's template and the rollout's chunk loop compile hocbf.runtime's unit and
    carry no DAQP update call, row scale, residual or fallback of their own."""
    from importlib import resources

    from hocbf.runtime import runtime_inline, runtime_sources
    from hocbf.sim import chunk_loop

    template = resources.files("hocbf.export").joinpath("templates/filter.c.in").read_text()
    for text in (template, chunk_loop._QP_TEMPLATE, chunk_loop._TEMPLATE):
        for own in (
            "update_ldp(",
            "row_scale(",
            "setup_daqp(",
            "least_violation(const",
            "void fallback(",
        ):
            assert own not in text, own
    assert '#include "step_outcome.c"' in template
    unit = "".join(v.decode() for v in runtime_sources().values())
    assert unit.count("update_ldp(HOCBF_UPDATE_ALL") == 0  # one masked call per API
    assert unit.count("daqp_update_ldp(mask") == 1 and unit.count(" update_ldp(mask") == 1
    assert "hocbf_cold_solve" in runtime_inline()


def near_zero_rows() -> StandIn:
    """Two rows on u (2,): ``x0 (1, -1) u >= x1`` (x0 around the row-scale floor 1e-12, x1
    down to 1e-18) and ``(1, 1) u >= x2``, written as the steps write them (divided by
    their scale, which leaves a row below the floor as it is)."""
    t, x, u_nom, lo, hi, dlo, dhi, p, s = _symbols(3, 2, 0, 1)
    rows, rhs = [], []
    for a, c in ((x[0] * ca.DM([1.0, -1.0]), x[1]), (ca.DM([1.0, 1.0]), x[2])):
        norm = ca.mmax(ca.fabs(a))
        scale = ca.if_else(norm >= 1e-12, norm, 1.0)  # the one row scale, written out
        rows.append(a / scale)
        rhs.append(c / scale)
    At, c = ca.horzcat(*rows), ca.vertcat(*rhs)
    flags = ca.vertcat(0.0, _finite(u_nom, At, c, lo, hi))
    outs = [ca.SX.eye(2), -u_nom, At, ca.vertcat(lo, c), ca.vertcat(hi, ca.inf, ca.inf)]
    outs += [ca.SX(1.0), ca.fmin(ca.fmax(u_nom, lo), hi), flags, ca.SX(0.0)]
    step = ca.Function("near_zero_step", [t, x, u_nom, lo, hi, dlo, dhi, p, s], outs,
                       IN_NAMES, OUT_NAMES)  # fmt: skip
    return StandIn(step, 3, 2, 0, 1, np.zeros(1), np.full(2, -1.0), np.full(2, 1.0),
                   {"zero": slice(0, 1)})  # fmt: skip


def test_rows_at_the_floor_get_one_scale_in_c_and_python(tmp_path):
    # on either side of ROW_NORM_FLOOR with right-hand sides from 1e-18 to 1e-3: the C
    # runtime's hocbf_row_scale and qp.problem.row_scales give every row one status (with
    # the floor as a zero row's scale in both, DAQP's update path in C called 0 >= 1e-5
    # feasible: 54 of these 400 rows were FAILED in C and INFEASIBLE in Python)
    rng = np.random.default_rng(5)
    n_rows = 400
    a = np.where(rng.random(n_rows) < 0.3, 0.0, 10.0 ** rng.uniform(-14, -10, n_rows))
    c0 = rng.choice([-1.0, 1.0], n_rows) * 10.0 ** rng.uniform(-18, -3, n_rows)
    c1 = rng.uniform(-1.0, 3.0, n_rows)
    u_nom = rng.uniform(-2.0, 2.0, (n_rows, 2))
    rows = np.column_stack([np.zeros(n_rows), a, c0, c1, u_nom])
    standin = near_zero_rows()
    export = export_c(standin.step, tmp_path, "near_zero", **standin.export_kwargs())
    build(export)
    c_status, py_status, du, _ = compare(standin, export, rows)
    counts = {code: int((py_status == code).sum()) for code in set(py_status.tolist())}
    assert counts.get(CODES[QPStatus.OPTIMAL], 0) >= 50, counts
    assert counts.get(CODES[QPStatus.INFEASIBLE], 0) >= 50, counts
    np.testing.assert_array_equal(c_status, py_status)
    # a zero row that holds only within the tolerance (0 < c <= PRIMAL_TOL): Python's DAQP
    # (its set-up path) moves its point by up to c, the C runtime leaves the row out
    tolerated = (np.abs(a) < 1e-12) & (c0 > 0) & (c0 <= 1e-6)
    assert du.size == n_rows  # every row solves a QP (mode 1, finite data)
    assert du[~tolerated].max() <= 1e-9, du[~tolerated].max()
    assert du.max() <= 1e-6, du.max()
