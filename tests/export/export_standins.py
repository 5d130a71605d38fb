"""Hand-built step Functions with the output layout of docs/architecture.md, and a NumPy
reference driver (hocbf.qp.solve_qp plus the status rules), for testing the C export
before the filters themselves produce ``flt.step_function``.

Step inputs:  (t, x, u_nom, lower, upper, lower_rate, upper_rate, p, s)
Step outputs: (H, f, At, blower, bupper, mode, u_pass, flags, diag)
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pytest

import hocbf
from hocbf.core.energy_barrier import EnergyBarrier
from hocbf.filters.adaptive_gain import adaptive_k_F_expr
from hocbf.qp import QP, QPStatus, solve_qp

CODES = {
    QPStatus.OPTIMAL: 0,
    QPStatus.INFEASIBLE: 1,
    QPStatus.NOT_ACTIVE: 2,
    QPStatus.FAILED: 3,
    QPStatus.OVERLAP: 4,
}


@dataclass
class StandIn:
    """A step Function plus what export_c needs to know about it."""

    step: ca.Function
    n_states: int
    n_controls: int
    n_params: int
    n_settings: int
    settings_values: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    diag_names: dict[str, slice] = field(default_factory=dict)

    def export_kwargs(self) -> dict:
        return {
            "n_states": self.n_states,
            "n_controls": self.n_controls,
            "n_params": self.n_params,
            "n_settings": self.n_settings,
            "settings_values": self.settings_values,
            "diag_names": self.diag_names,
            "lower": self.lower,
            "upper": self.upper,
        }


def _finite(*exprs: ca.SX) -> ca.SX:
    """1 when every entry is finite (NaN < inf is false), else 0."""
    ok = ca.SX(1.0)
    for e in exprs:
        for i in range(e.numel()):
            ok = ok * (ca.fabs(e[i]) < ca.inf)
    return ok


def _symbols(n: int, q: int, n_p: int, n_s: int) -> list[ca.SX]:
    return [
        ca.SX.sym("t"),
        ca.SX.sym("x", n),
        ca.SX.sym("u_nom", q),
        ca.SX.sym("lower", q),
        ca.SX.sym("upper", q),
        ca.SX.sym("lower_rate", q),
        ca.SX.sym("upper_rate", q),
        ca.SX.sym("p", n_p),
        ca.SX.sym("s", n_s),
    ]


OUT_NAMES = ["H", "f", "At", "blower", "bupper", "mode", "u_pass", "flags", "diag"]
IN_NAMES = ["t", "x", "u_nom", "lower", "upper", "lower_rate", "upper_rate", "p", "s"]


def double_integrator(u_max: float = 2.0, overlap_below: float | None = None) -> StandIn:
    """QP (13) on x = [px, py, vx, vy], u = [ax, ay], a disc obstacle p = [cx, cy, r].

    Settings s = [k1, k2, activation]: alpha_i(s) = k_i s, and the QP is solved only where
    b(x) <= activation (mode 0, u = clip(u_nom), elsewhere), a Type-2-like activation.
    Row 1 is the vacuous row ``0 z >= -inf`` of an inactive sub-filter. With
    ``overlap_below`` the overlap flag is raised where b(x) < overlap_below.
    """
    t, x, u_nom, lo, hi, dlo, dhi, p, s = _symbols(4, 2, 3, 3)
    pos, vel = x[:2], x[2:]
    d = pos - p[:2]
    b = ca.dot(d, d) - p[2] ** 2
    b_dot = 2 * ca.dot(d, vel)
    psi1 = b_dot + s[0] * b
    # psi1_dot = 2|v|^2 + 2 d.u + k1 b_dot >= -k2 psi1
    a = 2 * d
    c = -(2 * ca.dot(vel, vel) + s[0] * b_dot + s[1] * psi1)
    H = ca.SX.eye(2)
    f = -u_nom
    At = ca.horzcat(a, ca.SX.zeros(2, 1))
    blower = ca.vertcat(lo, c, -ca.inf)
    bupper = ca.vertcat(hi, ca.inf, ca.inf)
    mode = ca.if_else(b <= s[2], 1.0, 0.0)
    u_pass = ca.fmin(ca.fmax(u_nom, lo), hi)
    overlap = 0.0 if overlap_below is None else ca.if_else(b < overlap_below, 1.0, 0.0)
    flags = ca.vertcat(overlap, _finite(f, a, c, lo, hi))
    diag = ca.vertcat(b, psi1)
    step = ca.Function(
        "di_step",
        [t, x, u_nom, lo, hi, dlo, dhi, p, s],
        [H, f, At, blower, bupper, mode, u_pass, flags, diag],
        IN_NAMES,
        OUT_NAMES,
    )
    return StandIn(
        step,
        4,
        2,
        3,
        3,
        np.array([3.0, 2.0, 1.5]),
        np.full(2, -u_max),
        np.full(2, u_max),
        {"b": slice(0, 1), "psi1": slice(1, 2)},
    )


def _arm_rows(arm, syms, center, radius, k1, k2, alpha_e, k_F0):
    """The HOCBF row and the feasibility row (k_F of QP 22) of one arm obstacle, in the
    step's symbols: (a, c, Lg_b_F, c_F, b, b_F, k_F, rule)."""
    system = arm.system
    t, x, u_nom, lo, hi, dlo, dhi, p, s = syms
    barrier = hocbf.HOCBF(
        system, arm.obstacle_barrier(center, radius), [hocbf.Linear(k1), hocbf.Linear(k2)]
    )
    energy = EnergyBarrier(barrier, alpha_e, hocbf.Linear(1.0))
    feas = energy.feasibility
    ones_b = ca.DM.ones(barrier.relative_degree)
    ones_e = ca.DM.ones(energy.energy.relative_degree)

    def in_x(e: ca.SX) -> ca.SX:
        e = ca.substitute(e, barrier.delta, ones_b)
        e = ca.substitute(e, energy.energy.delta, ones_e)
        e = ca.substitute(e, ca.vertcat(*feas.bound_symbols), ca.vertcat(lo, hi, dlo, dhi))
        return ca.substitute(e, system.x, x)

    a, c = in_x(barrier.a_expr), in_x(barrier.c_expr)
    b_F, Lg_b_F = in_x(feas.b_F_expr), in_x(feas.Lg_b_F_expr)
    drift = in_x(feas.Lf_b_F_expr + feas.dt_b_F_expr)
    alpha_F = b_F  # Linear(1.0)
    k_adapt, rule, _ = adaptive_k_F_expr(k_F0, alpha_F, drift, Lg_b_F, a, -c, lo, hi)
    k_F = ca.if_else(b_F > 0, k_adapt, k_F0)
    rule = ca.if_else(b_F > 0, rule, -1.0)
    return a, c, Lg_b_F, -(drift + k_F * alpha_F), in_x(barrier.b_expr), b_F, k_F, rule


CASE1 = ((-1.0, 2.0), 0.1, 14.0, 4.0, 1.0, 1.85)
CASE2_SECOND = ((-0.6, 2.2), 0.1, 15.0, 1.5, 2.0, 1.0)


def arm_qp55(u_max: float = 5.0) -> StandIn:
    """QP (55) on the paper's arm, case 1: the HOCBF row of the obstacle barrier and the
    feasibility row of its energy barrier, k_F from QP (22) (no Remark 2 search: delta = 1).

    Settings s = [] ; no runtime parameters. diag = [b, b_F, k_F, rule].
    """
    arm = hocbf.models.PlanarArm3()
    syms = _symbols(6, 3, 0, 0)
    t, x, u_nom, lo, hi, dlo, dhi, p, s = syms
    a, c, Lg_b_F, c_F, b, b_F, k_F, rule = _arm_rows(arm, syms, *CASE1)
    At = ca.horzcat(a, Lg_b_F)
    rows_c = ca.vertcat(c, c_F)
    u_pass = ca.fmin(ca.fmax(u_nom, lo), hi)
    flags = ca.vertcat(0.0, _finite(u_nom, At, rows_c, lo, hi))
    outs = [ca.SX.eye(3), -u_nom, At, ca.vertcat(lo, rows_c), ca.vertcat(hi, ca.inf, ca.inf)]
    outs += [ca.SX(1.0), u_pass, flags, ca.vertcat(b, b_F, k_F, rule)]
    step = ca.Function("arm_step", syms, outs, IN_NAMES, OUT_NAMES)
    return StandIn(
        step,
        6,
        3,
        0,
        0,
        np.zeros(0),
        np.full(3, -u_max),
        np.full(3, u_max),
        {"b": slice(0, 1), "b_F": slice(1, 2), "k_F": slice(2, 3), "k_F_rule": slice(3, 4)},
    )


def arm_type2(u_max: float = 5.0) -> StandIn:
    """QP (60) on the arm, case 2: two QP (55) sub-filters switched by A_i = {0 <= b_i <=
    T(x)} (T the kinetic energy, eq. 57). Outside both: mode 0; inside one: its two rows,
    the other's rows vacuous (0 z >= -inf); inside both: all four rows, overlap flag.

    diag = [b_1, b_2, b_F1, b_F2, k_F1, k_F2].
    """
    arm = hocbf.models.PlanarArm3()
    syms = _symbols(6, 3, 0, 0)
    t, x, u_nom, lo, hi, dlo, dhi, p, s = syms
    kinetic = arm.kinetic_energy(x)
    cols, rhs, diag_b, diag_bF, diag_k, active = [], [], [], [], [], []
    for params in (CASE1, CASE2_SECOND):
        a, c, Lg_b_F, c_F, b, b_F, k_F, _ = _arm_rows(arm, syms, *params)
        on = ca.logic_and(b >= 0, b <= kinetic)
        active.append(on)
        for col, rhs_i in ((a, c), (Lg_b_F, c_F)):
            cols.append(ca.if_else(on, col, ca.SX.zeros(3)))
            rhs.append(ca.if_else(on, rhs_i, -ca.inf))
        diag_b.append(b)
        diag_bF.append(b_F)
        diag_k.append(k_F)
    At = ca.horzcat(*cols)
    rows_c = ca.vertcat(*rhs)
    live_c = ca.vertcat(*(ca.if_else(r == -ca.inf, 0.0, r) for r in rhs))
    u_pass = ca.fmin(ca.fmax(u_nom, lo), hi)
    mode = ca.if_else(ca.logic_or(active[0], active[1]), 1.0, 0.0)
    overlap = ca.if_else(ca.logic_and(active[0], active[1]), 1.0, 0.0)
    flags = ca.vertcat(overlap, _finite(u_nom, At, live_c, lo, hi))
    outs = [ca.SX.eye(3), -u_nom, At, ca.vertcat(lo, rows_c), ca.vertcat(hi, *[ca.inf] * 4)]
    outs += [mode, u_pass, flags, ca.vertcat(*diag_b, *diag_bF, *diag_k)]
    step = ca.Function("arm_type2_step", syms, outs, IN_NAMES, OUT_NAMES)
    return StandIn(
        step,
        6,
        3,
        0,
        0,
        np.zeros(0),
        np.full(3, -u_max),
        np.full(3, u_max),
        {"b": slice(0, 2), "b_F": slice(2, 4), "k_F": slice(4, 6)},
    )


def evaluate_rows(
    standin: StandIn, rows: np.ndarray, bounds: np.ndarray | None = None
) -> list[list[np.ndarray]]:
    """The step's outputs at each driver row [t, x, u_nom, p] (one mapped call); bounds
    (N, 4 q) [lower, upper, lower_rate, upper_rate] per row, or the stand-in's box."""
    n, q, n_p = standin.n_states, standin.n_controls, standin.n_params
    N = rows.shape[0]
    step = standin.step.map(N)
    if bounds is None:
        zeros = np.zeros(q)
        bounds = np.tile(np.concatenate([standin.lower, standin.upper, zeros, zeros]), (N, 1))
    args = [
        rows[:, 0][None, :],
        rows[:, 1 : 1 + n].T,
        rows[:, 1 + n : 1 + n + q].T,
        *(bounds[:, i * q : (i + 1) * q].T for i in range(4)),
        rows[:, 1 + n + q :].T.reshape(n_p, N),
        np.tile(standin.settings_values[:, None], (1, N)).reshape(standin.n_settings, N),
    ]
    outs = [np.asarray(o, dtype=float) for o in step(*args)]
    per_row = []
    for r in range(N):
        row_outs = []
        for o, i in zip(outs, range(len(outs)), strict=True):
            cols = standin.step.size2_out(i)
            row_outs.append(o[:, r * cols : (r + 1) * cols])
        per_row.append(row_outs)
    return per_row


def reference_rows(
    standin: StandIn, rows: np.ndarray, bounds: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`reference_step` on every row: u (N, q) (NaN for fallback rows), codes (N,)."""
    results = [_reference(standin, out) for out in evaluate_rows(standin, rows, bounds)]
    return np.array([r[0] for r in results]), np.array([r[1] for r in results])


def qp_of(out: list[np.ndarray]) -> QP:
    """The hocbf QP of one step's outputs, vacuous rows (c = -inf) dropped."""
    H, f, At, blower, bupper = out[:5]
    nz = H.shape[0]
    A = np.ascontiguousarray(At.T)
    c = blower.reshape(-1)[nz:]
    live = c > -np.inf
    return QP(
        np.ascontiguousarray(H),
        f.reshape(-1).copy(),
        np.ascontiguousarray(A[live]),
        c[live].copy(),
        blower.reshape(-1)[:nz].copy(),
        bupper.reshape(-1)[:nz].copy(),
    )


def evaluate(standin: StandIn, row: np.ndarray) -> list[np.ndarray]:
    """The step's outputs at one driver row [t, x, u_nom, p], as float arrays."""
    n, q = standin.n_states, standin.n_controls
    t, x, u_nom, p = row[0], row[1 : 1 + n], row[1 + n : 1 + n + q], row[1 + n + q :]
    zeros = np.zeros(q)
    out = standin.step(
        t, x, u_nom, standin.lower, standin.upper, zeros, zeros, p, standin.settings_values
    )
    return [np.asarray(o, dtype=float) for o in out]


def reference_step(standin: StandIn, row: np.ndarray) -> tuple[np.ndarray, int]:
    """u (q,) and status code of the Python semantics (architecture.md) at one row."""
    return _reference(standin, evaluate(standin, row))


def _reference(standin: StandIn, out: list[np.ndarray]) -> tuple[np.ndarray, int]:
    H, f, At, blower, bupper, mode, u_pass, flags, _ = out
    q = standin.n_controls
    u_pass = u_pass.reshape(-1)
    if mode.item() == 0:
        return u_pass, CODES[QPStatus.NOT_ACTIVE]
    if flags[1].item() == 0:
        return u_pass, CODES[QPStatus.FAILED]
    qp = qp_of(out)
    sol = solve_qp(qp)
    if sol.status is QPStatus.OPTIMAL:
        u = np.clip(sol.u[:q], qp.lower[:q], qp.upper[:q])
    else:
        u = np.full(q, np.nan)  # fallback inputs are compared separately
    code = CODES[sol.status]
    if flags[0].item() != 0:
        code = CODES[QPStatus.OVERLAP]
    return u, code


needs_cc = pytest.mark.skipif(
    shutil.which("make") is None or shutil.which("cc") is None, reason="needs make and cc"
)


def di_rows(n_rows: int, seed: int = 0) -> np.ndarray:
    """Driver rows [t, x (4), u_nom (2), p (3)] around the obstacle at (0.3, 0.2), r 0.5."""
    rng = np.random.default_rng(seed)
    p = np.array([0.3, 0.2, 0.5]) + 0.1 * rng.normal(size=(n_rows, 3))
    return np.column_stack(
        [
            rng.uniform(0, 5, n_rows),
            rng.normal(size=(n_rows, 4)),
            4 * rng.normal(size=(n_rows, 2)),
            p,
        ]
    )


def arm_rows(n_rows: int, seed: int = 0) -> np.ndarray:
    """Driver rows [t, x (6), u_nom (3)]: joint angles and rates near the case-1 path."""
    rng = np.random.default_rng(seed)
    q = rng.uniform([-0.2, -0.6, 0.0], [1.2, 0.6, 1.6], size=(n_rows, 3))
    qd = rng.normal(scale=1.0, size=(n_rows, 3))
    return np.column_stack([rng.uniform(0, 8, n_rows), q, qd, 4 * rng.normal(size=(n_rows, 3))])
