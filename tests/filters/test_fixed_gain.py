"""FeasibilityGuaranteedFilter(adapt_k_F=False): k_F = k_F0 always, all else unchanged."""

import numpy as np
import pytest
from oracles import feasibility_qp

import hocbf
from hocbf import HOCBF, FeasibilityGuaranteedFilter, InputBounds, Linear
from hocbf.models import disc_obstacle, double_integrator

PLANE = double_integrator(2)
DISC = HOCBF(PLANE, disc_obstacle((1.0, 0.0), 0.4), [Linear(2.0), Linear(3.0)])
BOX = InputBounds([-2.0, -2.0], [2.0, 2.0])
K_F0 = 1.0


def adaptive_and_fixed():
    return (
        FeasibilityGuaranteedFilter(PLANE, DISC, BOX, k_F0=K_F0),
        FeasibilityGuaranteedFilter(PLANE, DISC, BOX, k_F0=K_F0, adapt_k_F=False),
    )


def state_where_theorem1_raises_k_F(adaptive):
    rng = np.random.default_rng(3)
    for _ in range(5000):
        x = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)])
        if DISC.value(x) < 0 or adaptive.b_F(0.0, x) <= 1e-3:
            continue
        info = adaptive.solve(0.0, x, np.zeros(2)).info
        if info["k_F"] > K_F0 + 1e-3 and not info["remark2"]:
            return x
    raise AssertionError("no sampled state where Theorem 1 raises k_F")


def test_fixed_gain_changes_only_the_feasibility_row_right_hand_side():
    adaptive, fixed = adaptive_and_fixed()
    x = state_where_theorem1_raises_k_F(adaptive)
    u_nom = np.zeros(2)
    a_info, f_info = adaptive.solve(0.0, x, u_nom).info, fixed.solve(0.0, x, u_nom).info
    assert f_info["k_F"] == K_F0 and f_info["k_F_rule"] == "fixed"
    assert set(f_info) == set(a_info)
    qa, qf = adaptive.build_qp(0.0, x, u_nom), fixed.build_qp(0.0, x, u_nom)
    np.testing.assert_array_equal(qa.A, qf.A)
    assert qf.c[0] == qa.c[0]
    # rhs = -(drift + k_F alpha_F(b_F)) with alpha_F = Linear(1), stated at unit
    # inf-norm: divided by the raw row's ||L_g b_F||_inf (from the NumPy oracle)
    raw, _ = feasibility_qp(adaptive, 0.0, x, u_nom)
    scale = np.abs(raw.A[1]).max()
    expected = qa.c[1] + (a_info["k_F"] - K_F0) * a_info["b_F"] / scale
    assert qf.c[1] == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_remark2_still_fires_with_a_fixed_gain():
    # the b_F = 0 state of test_feasibility_filter: 1-D wall, b_F = 0 at this v
    line = double_integrator(1)
    k1, k2, U, p = 4.0, 1.0, 0.1, 0.5
    wall = HOCBF(line, lambda x: 1 - x[0], [Linear(k1), Linear(k2)])
    flt = FeasibilityGuaranteedFilter(line, wall, InputBounds([-U], [U]), adapt_k_F=False)
    v = (k1 * k2 * (1 - p) + U) / (k1 + k2)
    info = flt.solve(0.0, [p, v], [0.0]).info
    assert info["remark2"] is True and info["b_F"] > 0
    assert info["k_F_rule"] == "fixed" and info["k_F"] == 1.0


def test_gain_stays_at_k_F0_over_a_run_and_repr_says_so():
    line = double_integrator(1)
    wall = HOCBF(line, lambda x: 1.0 - x[0], [Linear(3.0), Linear(3.0)])
    flt = FeasibilityGuaranteedFilter(
        line, wall, InputBounds([-1.0], [1.0]), k_F0=0.5, adapt_k_F=False
    )
    traj = hocbf.simulate(line, lambda t, x: [0.5], flt, x0=[0.0, 1.3], dt=1e-3, duration=1.0)
    np.testing.assert_array_equal(traj.info["k_F"], 0.5)
    assert set(traj.info["k_F_rule"]) == {"fixed"}
    assert "adapt_k_F=False" in repr(flt)
