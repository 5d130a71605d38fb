"""hocbf.qp.measure's symbolic verdict against an independent NumPy oracle.

The oracle restates, in NumPy, the residual of qp.verify on rows at unit inf-norm and
the KKT conditions in CasADi's/DAQP's sign convention; random QPs (solved by DAQP, then
perturbed or spoiled with NaN/inf entries, switched-off rows c = -inf and broken boxes)
must get the same residual and the same verdict from both.
"""

import daqp
import numpy as np
import pytest

from hocbf.qp import PRIMAL_TOL
from hocbf.qp.measure import KKT_TOL, verdict_function


def oracle(H, f, A, c, lo, hi, z, lam_a, lam_x):
    """(residual, verified) written from the definitions, row by row."""
    vacuous = np.isneginf(c) & np.all(A == 0, axis=1)
    data_ok = (
        np.isfinite(H).all() and np.isfinite(f).all() and np.isfinite(A).all()
        and bool(np.all(np.isfinite(c) | vacuous))
        and bool(np.all(lo <= hi)) and bool(np.all(lo < np.inf)) and bool(np.all(hi > -np.inf))
    )  # fmt: skip
    if not (data_ok and np.isfinite(z).all()):
        return np.inf, False
    worst = 0.0
    for j in range(len(z)):
        worst = max(worst, lo[j] - z[j], z[j] - hi[j])
    for i in range(len(c)):
        if not vacuous[i]:
            worst = max(worst, c[i] - sum(A[i, j] * z[j] for j in range(len(z))))
    if not (np.isfinite(lam_a).all() and np.isfinite(lam_x).all()):
        return worst, False
    Hz, force = H @ z, A.T @ lam_a
    size = max(1.0, *np.abs(f), *np.abs(Hz), *np.abs(force), *np.abs(lam_x))
    tol = KKT_TOL * size
    kkt = np.abs(Hz + f + force + lam_x).max() <= tol
    for i in range(len(c)):
        active = A[i] @ z - c[i] <= PRIMAL_TOL
        kkt &= lam_a[i] <= tol and (lam_a[i] >= -tol or active)
    for j in range(len(z)):
        kkt &= lam_x[j] >= -tol or z[j] - lo[j] <= PRIMAL_TOL
        kkt &= lam_x[j] <= tol or hi[j] - z[j] <= PRIMAL_TOL
    return worst, bool(kkt and worst <= PRIMAL_TOL)


def random_case(rng, nz, k):
    M = rng.standard_normal((nz, nz))
    H = M @ M.T + nz * np.eye(nz)
    f = rng.standard_normal(nz)
    A = rng.standard_normal((k, nz))
    A /= np.abs(A).max(axis=1, keepdims=True)  # unit inf-norm, as the steps state them
    c = rng.uniform(-1.5, 1.0, k)
    lo, hi = -rng.uniform(0.5, 2.0, nz), rng.uniform(0.5, 2.0, nz)
    off = rng.random(k) < 0.25  # switched-off rows
    A[off], c[off] = 0.0, -np.inf
    live = ~off
    sense = np.zeros(nz + live.sum(), dtype=np.intc)
    z, _, flag, info = daqp.solve(
        H, f, np.ascontiguousarray(A[live]), np.concatenate([hi, np.full(live.sum(), np.inf)]),
        np.concatenate([lo, c[live]]), sense,
    )  # fmt: skip
    lam = info["lam"]
    lam_x, lam_a = lam[:nz].copy(), np.zeros(k)
    lam_a[live] = lam[nz:]
    return [H, f, A, c, lo, hi, np.asarray(z, dtype=float), lam_a, lam_x], flag


def spoil(rng, case):
    """One change that a verdict must notice (or, for a vacuous row, must not)."""
    H, f, A, c, lo, hi, z, lam_a, lam_x = (np.array(v, dtype=float) for v in case)
    kind = rng.integers(9)
    bad = rng.choice([np.nan, np.inf, -np.inf])
    if kind == 0:
        z = z + rng.normal(0, 0.05, z.shape)
    elif kind == 1:
        lam_x = lam_x + rng.normal(0, 1e-3, lam_x.shape)
    elif kind == 2 and len(c):
        A[rng.integers(len(c)), rng.integers(len(z))] = bad
    elif kind == 3 and len(c):
        c[rng.integers(len(c))] = bad  # -inf on a live row is non-finite data
    elif kind == 4:
        H[rng.integers(len(z)), rng.integers(len(z))] = bad
    elif kind == 5:
        (lo if rng.random() < 0.5 else hi)[rng.integers(len(z))] = rng.choice([np.nan, bad])
    elif kind == 6:  # an empty box, or one side at -inf on both bounds
        lo[0], hi[0] = (1.0, -1.0) if rng.random() < 0.5 else (-np.inf, -np.inf)
    elif kind == 7:
        z[rng.integers(len(z))] = bad
    elif len(c):
        lam_a[rng.integers(len(c))] = rng.choice([np.nan, 0.5])
    return [H, f, A, c, lo, hi, z, lam_a, lam_x]


def symbolic(fn, case):
    H, f, A, c, lo, hi, z, lam_a, lam_x = case
    blower, bupper = np.concatenate([lo, c]), np.concatenate([hi, np.full(len(c), np.inf)])
    residual, verified = fn(H, f, A.T, blower, bupper, z, lam_a, lam_x)
    return float(residual), float(verified)


@pytest.mark.parametrize("nz,k", [(1, 0), (1, 2), (3, 1), (3, 4)])
def test_symbolic_verdict_matches_the_numpy_oracle(nz, k):
    rng = np.random.default_rng(100 * nz + k)
    fn = verdict_function(nz, k)
    seen = set()
    for trial in range(150):
        case, flag = random_case(rng, nz, k)
        if trial % 2:
            case = spoil(rng, case)
        want_res, want_ok = oracle(*case)
        got_res, got_ok = symbolic(fn, case)
        seen.add((want_ok, flag))
        assert got_ok == float(want_ok), (trial, case)
        if np.isfinite(want_res):
            assert got_res == pytest.approx(want_res, abs=1e-12)
        else:
            assert got_res == np.inf
    assert (True, 1) in seen and any(not ok for ok, _ in seen)  # both verdicts occur


def test_a_certified_infeasible_point_is_not_verified():
    # x >= 2 in the box [-1, 1]: whatever DAQP returns violates the row by 1
    fn = verdict_function(1, 1)
    case = [np.eye(1), np.zeros(1), np.ones((1, 1)), np.array([2.0]), -np.ones(1),
            np.ones(1), np.ones(1), np.zeros(1), np.zeros(1)]  # fmt: skip
    assert symbolic(fn, case) == (1.0, 0.0)
    assert oracle(*case) == (1.0, False)
