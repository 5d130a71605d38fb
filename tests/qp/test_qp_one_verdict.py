"""The numeric step and the rollout trust DAQP's answer by one rule (issue 20).

``flt.solve`` trusts DAQP's answer through :class:`hocbf.qp.fast.PreparedQP`; the compiled
rollout's step through :func:`hocbf.qp.measure.verdict_function` with the filter's
constant Hessian folded in (``sim.compiled_step.post_functions``); any step either does
not trust goes to :func:`hocbf.qp.solve.verify`. On 100,020 fuzzed QPs in the step's form
(rows divided by their scale), degenerate ones included, both must give the same verdict,
never trust non-finite data, and agree with the NumPy reference measure (qp.verify).

The named cases are QPs where the two disagreed before (commit b19686b): PreparedQP had a
data check of its own and no KKT check, and the compiled measure judged a zero row by
its raw gap where qp.verify and the C runtime divided it by a floor of 1e-12.
"""

import math

import numpy as np
import pytest

from hocbf.qp import PRIMAL_TOL, QP, QPStatus
from hocbf.qp.fast import PreparedQP
from hocbf.qp.measure import verdict_function
from hocbf.qp.problem import drop_vacuous_rows, row_scales
from hocbf.qp.verify import residual

KINDS = ("plain", "filter", "tiny_scale", "huge_scale", "near_zero", "zero_row",
         "switched_off", "near_infeasible", "ties", "ill_conditioned", "nonfinite")  # fmt: skip
SHAPES = ((1, 1), (2, 3), (4, 2))
PER_BATCH = 3031  # 11 kinds x 3 shapes x 3031 = 100,023 QPs


def fuzz_batch(rng, kind, N, nz, k):
    """N QPs (H (N, nz, nz), f, A (N, k, nz), c, lower, upper) of ``kind``, rows in the
    step's form (divided by their scale, which leaves a zero row as it is)."""
    M = rng.standard_normal((N, nz, nz))
    H = M @ M.transpose(0, 2, 1) + 0.1 * np.eye(nz)
    f = rng.standard_normal((N, nz)) * 10.0 ** rng.uniform(-1, 2, (N, 1))
    A = rng.standard_normal((N, k, nz))
    c = rng.standard_normal((N, k)) * rng.uniform(0, 3, (N, 1))
    width = 10.0 ** rng.uniform(-1, 2, (N, nz))
    lo, hi = -width * rng.uniform(0.1, 1, (N, nz)), width * rng.uniform(0.1, 1, (N, nz))
    rows, cols = np.arange(N), rng.integers(0, nz, N)
    if kind == "filter":  # one constant diagonal weight, f = -W u_nom, as a filter's step
        H = np.broadcast_to(np.diag(rng.uniform(0.5, 2.0, nz)), (N, nz, nz)).copy()
        f = -(H @ rng.uniform(-3, 3, (N, nz, 1)))[..., 0]
    elif kind == "tiny_scale":
        s = 10.0 ** rng.uniform(-11.9, -6, (N, k))
        A, c = A * s[..., None], c * s
    elif kind == "huge_scale":
        s = 10.0 ** rng.uniform(6, 12, (N, k))
        A, c, H, f = A * s[..., None], c * s, H * 1e4, f * 1e4
    elif kind == "near_zero":  # rows on either side of the floor, c down to 1e-18
        A = A * 10.0 ** rng.uniform(-16, -11, (N, k, 1))
        c = c * 10.0 ** rng.uniform(-18, -3, (N, k))
    elif kind == "zero_row":
        pick = rng.random((N, k)) < 0.5
        A[pick] = 0.0
        tiny = 10.0 ** rng.uniform(-20, -4, (N, k)) * rng.choice([-1.0, 1.0], (N, k))
        c = np.where(pick, tiny, c)
    elif kind == "switched_off":  # Type-2's inactive rows 0 z >= -inf
        pick = rng.random((N, k)) < 0.5
        A[pick], c[pick] = 0.0, -np.inf
    elif kind == "near_infeasible":  # row 0 at the edge of the box's reach
        reach = np.where(A[:, 0] > 0, A[:, 0] * hi, A[:, 0] * lo).sum(axis=1)
        c[:, 0] = reach + rng.choice([-1.0, 1.0], N) * 10.0 ** rng.uniform(-9, -4, N)
    elif kind == "ties":  # repeated rows, inputs fixed by equal bounds
        A[:, 1:], c[:, 1:] = A[:, :1], c[:, :1]
        lo = np.where(rng.random((N, nz)) < 0.4, hi, lo)
    elif kind == "ill_conditioned":
        Q, _ = np.linalg.qr(rng.standard_normal((N, nz, nz)))
        d = 10.0 ** rng.uniform(-6, 6, (N, nz))
        H = Q @ (d[:, :, None] * Q.transpose(0, 2, 1))
        H = 0.5 * (H + H.transpose(0, 2, 1))
    elif kind == "nonfinite":  # one NaN or inf in A, c, f, H or the box per QP
        where = rng.integers(0, 5, N)
        v = np.array([np.nan, np.inf, -np.inf])[rng.integers(0, 3, N)]
        i = rng.integers(0, k, N)
        for slot, (arr, index) in enumerate(((A, (i, cols)), (c, (i,)), (f, (cols,)),
                                             (H, (cols, cols)), (lo, (cols,)))):  # fmt: skip
            m = where == slot
            value = np.where(v[m] == -np.inf, np.inf, v[m]) if slot == 4 else v[m]
            arr[(rows[m], *(ix[m] for ix in index))] = value
    with np.errstate(all="ignore"):
        scale = row_scales(A.reshape(N * k, nz)).reshape(N, k)
        scale = np.where(np.isfinite(scale), scale, 1.0)  # keep a NaN/inf entry in the data
        return H, f, A / scale[..., None], c / scale, lo, hi


def numeric_step(H, f, A, c, lo, hi, hessian=None, statuses=None):
    """PreparedQP as the filters' driver builds it (``hessian``: the constant H, as a
    filter's): (trusted (N,), z (N, nz), lam (N, nz + k), residual (N,) of the trusted
    points); ``statuses``: a list that receives each QP's final status (``solve()``)."""
    N, nz = f.shape
    k = c.shape[1]
    prepared = PreparedQP(nz, k, scaled_rows=True, hessian=hessian)
    trusted, res = np.zeros(N, dtype=bool), np.full(N, np.nan)
    Z, lam = np.zeros((N, nz)), np.zeros((N, nz + k))
    for i in range(N):
        prepared.H[:] = H[i]
        prepared.f[:] = f[i]
        prepared.A[:] = A[i]
        prepared.blower[:nz], prepared.blower[nz:] = lo[i], c[i]
        prepared.bupper[:nz] = hi[i]
        point = prepared.solve_point()
        trusted[i] = point is not None
        if trusted[i]:
            res[i] = prepared.residual
        Z[i], lam[i] = prepared._u, prepared._lam  # DAQP's point and multipliers
        if statuses is not None:
            statuses.append(prepared.solve().status)
    return trusted, Z, lam, res


def rollout_verdict(H, f, A, c, lo, hi, Z, lam, hessian=None):
    """(residual, verified) of the measure Function the rollout's step evaluates, mapped
    over the batch (``hessian``: the constant H folded in, as the rollout builds it)."""
    N, nz = f.shape
    k = c.shape[1]
    fn = verdict_function(nz, k, hessian).map(N)
    args = [f.T, A.transpose(2, 0, 1).reshape(nz, N * k),
            np.hstack([lo, c]).T, np.hstack([hi, np.full((N, k), np.inf)]).T,
            Z.T, lam[:, nz:].T, lam[:, :nz].T]  # fmt: skip
    if hessian is None:
        args.insert(0, H.transpose(1, 0, 2).reshape(nz, N * nz))
    out = fn(*args)
    return np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel() > 0.5


def numpy_residual(H, f, A, c, lo, hi, z):
    """qp.verify.residual, the NumPy reference measure (switched-off rows left out)."""
    return residual(drop_vacuous_rows(QP(H, f, A, c, lo, hi)), z)


def _size(data, Z, i):
    """The magnitude the measure's round-off scales with: 1 + |z| + |c| (finite)."""
    c = data[3][i]
    return 1.0 + float(np.abs(Z[i]).max()) + float(np.abs(c[np.isfinite(c)]).max(initial=0.0))


def test_numeric_step_and_rollout_trust_the_same_answers():
    rng = np.random.default_rng(20)
    count, trusted_total = 0, 0
    for kind in KINDS:
        for nz, k in SHAPES:
            data = fuzz_batch(rng, kind, PER_BATCH, nz, k)
            trusted, Z, lam, res = numeric_step(*data)
            rollout_res, verified = rollout_verdict(*data, Z, lam)
            bad = np.flatnonzero(trusted != verified)
            assert bad.size == 0, (kind, nz, k, bad[:5], [d[bad[0]] for d in data])
            if kind == "filter":  # the driver's and the rollout's own: the constant H folded in
                hessian = data[0][0]
                driver, Z_d, lam_d, res_d = numeric_step(*data, hessian=hessian)
                _, folded = rollout_verdict(*data, Z_d, lam_d, hessian=hessian)
                np.testing.assert_array_equal(driver, folded)
                np.testing.assert_array_equal(driver, trusted)
                np.testing.assert_array_equal(res_d[driver], res[driver])
            if kind == "nonfinite":  # never trusted, and never OPTIMAL after verify either
                assert not trusted.any()
                statuses = []
                numeric_step(*data, statuses=statuses)
                assert QPStatus.OPTIMAL not in statuses
            np.testing.assert_array_equal(res[trusted], rollout_res[trusted])
            # the NumPy reference measure agrees with the trusted residuals (every 7th)
            for i in np.flatnonzero(trusted)[::7]:
                ref = numpy_residual(*(d[i] for d in data), Z[i])
                assert ref <= PRIMAL_TOL, (kind, i)
                assert ref == pytest.approx(res[i], abs=1e-15 * _size(data, Z, i)), (kind, i)
            count += PER_BATCH
            trusted_total += int(trusted.sum())
    assert count >= 100_000
    assert 0.5 * count < trusted_total < count  # both verdicts occur


# -- the QPs where the two rules disagreed before ------------------------------------------

SWITCHED_OFF_ROW = (  # a Type-2 filter's inactive row 0 z >= -inf
    [[1.235701355159106, 1.0657602758064477], [1.0657602758064477, 1.1047914658600255]],
    [7.257309060087696, 33.986535171865164],
    [[1.0, -0.7579732182571037], [0.0, 0.0]],
    [7.404174293153948, -math.inf],
    [-0.041773302131561885, -59.28306611281234],
    [0.02582481496904645, 54.07381158345649],
)
ILL_CONDITIONED_H = (  # cond(H) ~ 1e10: DAQP's point is feasible, its stationarity is not
    [[829338.484299799, -113671.69047054392], [-113671.69047054392, 15580.19248264707]],
    [8.715767400192467, -6.257366770780434],
    [[1.0, -0.9212848189612818], [0.7414041128533911, -1.0]],
    [-0.7499149009186814, -2.0853526599178975],
    [-0.0313697638283205, -0.5644564605319916],
    [0.09441602427652242, 0.36445545569967197],
)
ZERO_ROW_TINY_C = (  # 0 z >= 1.8e-18
    [[0.3560077512735097]],
    [14.732630497370042],
    [[0.0]],
    [1.7825635420622185e-18],
    [-8.119405541245452],
    [14.942358382224285],
)


def _one(case):
    return tuple(np.asarray(v, dtype=float)[None] for v in case)


@pytest.mark.parametrize(
    "case, trusted",
    [
        # before: PreparedQP's data sum read the -inf and sent the step to verify (every
        # Type-2 step with an inactive sub-filter), the rollout trusted it
        pytest.param(SWITCHED_OFF_ROW, True, id="switched_off_row"),
        # before: PreparedQP trusted it (no KKT check), the rollout handed it back
        pytest.param(ILL_CONDITIONED_H, False, id="ill_conditioned_H"),
        # before: both compiled verdicts trusted the raw gap 1.8e-18, while qp.verify and
        # the exported C read 1.8e-6 > PRIMAL_TOL on the floor's scale 1e-12
        pytest.param(ZERO_ROW_TINY_C, True, id="zero_row_tiny_c"),
    ],
)
def test_qps_the_rules_disagreed_on(case, trusted):
    data = _one(case)
    statuses = []
    got, Z, lam, res = numeric_step(*data, statuses=statuses)
    # an answer the verdict does not trust goes to verify (in the rollout: by handing the
    # step back), which accepts DAQP's point here on its residual
    assert statuses == [QPStatus.OPTIMAL]
    rollout_res, verified = rollout_verdict(*data, Z, lam)
    assert got[0] == verified[0] == trusted
    ref = numpy_residual(*(d[0] for d in data), Z[0])
    assert ref == pytest.approx(rollout_res[0], abs=1e-15 * _size(data, Z, 0))
    assert (ref <= PRIMAL_TOL) or not trusted


def test_the_c_runtime_states_the_same_constants():
    # hocbf_row_scale and hocbf_residual (C) read these; one constant each with Python's
    import re
    from importlib import resources

    from hocbf.qp.problem import ROW_NORM_FLOOR

    header = resources.files("hocbf.runtime").joinpath("step_outcome.h").read_text()
    for name, value in (("HOCBF_ROW_NORM_FLOOR", ROW_NORM_FLOOR), ("HOCBF_PRIMAL_TOL", PRIMAL_TOL)):
        found = re.search(rf"#define {name} (\S+)", header)
        assert found is not None and float(found.group(1)) == value, name
