"""k_F_method="exact": the least k >= k_F0 making QP (20) feasible (filters/exact_gain.py),
checked against a vertex enumeration over 10,000 states and scipy's LP in (u, k)."""

import numpy as np
import pytest
from lp_oracle import least_k_linprog, max_over_box_and_row, step_rows

from hocbf import HOCBF, EnergyBarrier, FeasibilityGuaranteedFilter, InputBounds, Linear
from hocbf.models import PlanarArm3, disc_obstacle, double_integrator

ARM = PlanarArm3()
K_F0 = 1.85


def arm_filters(b_F_from, **kw):
    bar = HOCBF(ARM.system, ARM.obstacle_barrier((-1.0, 2.0), 0.1), [Linear(14.0), Linear(4.0)])
    bounds = InputBounds([-1.0] * 3, [1.0] * 3)
    make = lambda **k: FeasibilityGuaranteedFilter(  # noqa: E731
        ARM.system, EnergyBarrier(bar, 1.0, b_F_from=b_F_from), bounds, k_F0=K_F0,
        compile="vm", **k,
    )  # fmt: skip
    return make(), make(k_F_method="exact", **kw), bar


def di_filters(**kw):
    sys = double_integrator(2)
    bar = HOCBF(sys, disc_obstacle((0.0, 0.0), 0.5), [Linear(2.0), Linear(3.0)])
    bounds = InputBounds([-1.0] * 2, [1.0] * 2)
    make = lambda **k: FeasibilityGuaranteedFilter(sys, bar, bounds, k_F0=K_F0, compile="vm", **k)  # noqa: E731
    return make(), make(k_F_method="exact", **kw), bar


def arm_states(n, seed):
    rng = np.random.default_rng(seed)
    q = np.array([0.45, 0.0, 0.6]) + rng.uniform(-0.6, 0.6, (n, 3))
    return np.hstack([q, rng.uniform(-1.5, 1.5, (n, 3))])


def di_states(n, seed):
    return np.random.default_rng(seed).uniform(-2, 2, (n, 4))


CASES = {
    "arm_energy": (lambda: arm_filters("energy"), arm_states),
    "arm_row": (lambda: arm_filters("row"), arm_states),
    "double_integrator": (di_filters, di_states),
}


def _least_k(rows, k_exact):
    """Per state, what the vertex oracle says: the least k >= K_F0 (inf: none exists)."""
    a, c, g, d = rows["a"], rows["c"], rows["g"], rows["d"]
    b_F = rows["diag"]["b_F"]
    drift = -d - k_exact * b_F  # d = -(drift + k alpha_F(b_F)), alpha_F = identity
    M = max_over_box_and_row(g, a, c, rows["lower"], rows["upper"])
    with np.errstate(invalid="ignore"):
        need = np.maximum(K_F0, (-drift - M) / b_F)
    return need, drift


@pytest.mark.parametrize("name", sorted(CASES))
def test_exact_gain_is_the_least_feasible_k_over_10000_states(name):
    make, sample = CASES[name]
    paper, exact, _ = make()
    xs = sample(10000, seed=3)
    rows = step_rows(exact, xs)
    diag = rows["diag"]
    applies = (diag["b_F"] > 0) & np.isin(diag["k_F_rule"], [0, 6, 7])  # not Remark 2's
    k = diag["k_F"]
    need, _ = _least_k(rows, k)
    some_k = applies & np.isfinite(need)
    assert some_k.sum() > 1000
    np.testing.assert_allclose(k[some_k], need[some_k], rtol=1e-7, atol=1e-7)
    assert np.all(diag["k_F_rule"][applies & ~np.isfinite(need)] == 7)  # no_feasible_k
    # never above QP (22) where some k works, nor where (22)'s k works
    k_paper = step_rows(paper, xs)["diag"]["k_F"]
    assert np.all(k[some_k] <= k_paper[some_k] * (1 + 1e-9) + 1e-9)


@pytest.mark.parametrize("name", sorted(CASES))
def test_exact_gain_matches_linprog_in_u_and_k(name):
    make, sample = CASES[name]
    _, exact, _ = make()
    xs = sample(600, seed=4)
    rows = step_rows(exact, xs)
    diag = rows["diag"]
    k = diag["k_F"]
    _, drift = _least_k(rows, k)
    checked = 0
    for i in np.flatnonzero((diag["b_F"] > 0) & np.isin(diag["k_F_rule"], [0, 6, 7])):
        want = least_k_linprog(
            rows["a"][i], rows["c"][i], rows["g"][i], diag["b_F"][i], -drift[i], K_F0,
            rows["lower"], rows["upper"],
        )  # fmt: skip
        if np.isinf(want):
            assert diag["k_F_rule"][i] == 7
        else:
            assert k[i] == pytest.approx(want, rel=1e-6, abs=1e-6)
            checked += 1
    assert checked > 100


def test_exact_gain_makes_qp20_feasible_where_the_paper_rule_spikes():
    paper, exact, _ = di_filters()
    xs = di_states(2000, seed=5)
    kp, ke = step_rows(paper, xs)["diag"]["k_F"], step_rows(exact, xs)["diag"]["k_F"]
    assert np.nanmax(ke) < np.nanmax(kp)
    for i in np.argsort(-np.nan_to_num(kp))[:20]:
        assert exact.solve(0.0, xs[i], np.zeros(2)).status.name == "OPTIMAL"


def test_cap_bounds_k_F_and_reports_when_it_gives_up_the_step_guarantee():
    dt, frac = 1e-2, 0.5
    _, capped, _ = di_filters(k_F_cap=(dt, frac))
    _, free, _ = di_filters()
    xs = di_states(3000, seed=6)
    dc, df = step_rows(capped, xs)["diag"], step_rows(free, xs)["diag"]
    assert np.nanmax(dc["k_F"]) <= frac / dt
    cut = df["k_F"] > frac / dt
    assert cut.any()
    np.testing.assert_array_equal(dc["k_F_capped"].astype(bool), cut)
    np.testing.assert_array_equal(dc["cap_gave_up"].astype(bool), cut & (df["b_F"] > 0))
    i = np.flatnonzero(cut & (df["b_F"] > 0))[0]
    assert capped.solve(0.0, xs[i], np.zeros(2)).status.name == "INFEASIBLE"


@pytest.mark.parametrize("bad", [(0.0, 0.5), (1e-3, 1.0), (1e-3, -0.1), "x", (1e-3,)])
def test_bad_cap_is_rejected(bad):
    with pytest.raises(ValueError, match="k_F_cap"):
        di_filters(k_F_cap=bad)


def test_unknown_k_F_method_is_rejected():
    with pytest.raises(ValueError, match="k_F_method"):
        di_filters()[0].__class__(*_di_args(), k_F_method="lp")


def _di_args():
    sys = double_integrator(2)
    bar = HOCBF(sys, disc_obstacle((0.0, 0.0), 0.5), [Linear(2.0), Linear(3.0)])
    return sys, bar, InputBounds([-1.0] * 2, [1.0] * 2)


def test_cap_does_not_claim_to_give_up_where_no_k_exists():
    _, capped, _ = arm_filters("energy", k_F_cap=(1e-3, 0.5))
    xs = arm_states(3000, seed=7)
    d = step_rows(capped, xs)["diag"]
    none = d["k_F_rule"] == 7  # no_feasible_k
    assert none.any() and not d["cap_gave_up"][none].any()
