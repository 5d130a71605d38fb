"""The verdict's two forms (hocbf.qp.measure.verdict_function, SX and MX) against the
per-row statement main had before (tests/qp/unrolled_verdict.py), bit for bit.

The MX form states every row test on whole vectors, so its generated C is a few loops
whatever k (gcc's time on the SX form's straight-line code grows faster than k). Both
forms, in CasADi's VM and compiled, and PreparedQP's flat-input Function around them,
must give the same residual and verdict as the reference on random QPs: DAQP's answers,
perturbed ones, zero rows, switched-off rows (c = -inf), non-finite data, broken boxes.
"""

import casadi as ca
import numpy as np
import pytest
import test_qp_measure as cases
import unrolled_verdict

from hocbf.core.compiled import CompileMode, compile_native
from hocbf.qp import fast
from hocbf.qp.measure import LOOP_ROWS, verdict_function, violation_function


def _case(rng, nz, k, trial):
    case, _ = cases.random_case(rng, nz, k)
    if trial % 2:
        case = cases.spoil(rng, case)
    H, f, A, c, lo, hi, z, lam_a, lam_x = case
    if k and trial % 5 == 0:  # a zero row that is not switched off (c finite)
        i = rng.integers(k)
        A[i], c[i] = 0.0, rng.choice([-1.0, 0.0, 0.5])
    return H, f, A, c, lo, hi, z, lam_a, lam_x


def _flat(case, hessian):
    H, f, A, c, lo, hi, z, lam_a, lam_x = case
    k = len(c)
    blower, bupper = np.r_[lo, c], np.r_[hi, np.full(k, np.inf)]
    args = [f, A.T, blower, bupper, z, lam_a, lam_x]
    return args if hessian is not None else [H, *args]


def _bits(values):
    return np.array([float(v) for v in values]).tobytes()


@pytest.mark.parametrize("nz,k", [(1, 0), (2, 1), (3, 6), (2, 33)])
@pytest.mark.parametrize("folded", [False, True])
def test_both_forms_equal_the_unrolled_verdict_bitwise(nz, k, folded):
    rng = np.random.default_rng(7 * nz + k + 100 * folded)
    seen = set()
    for trial in range(120):
        case = _case(rng, nz, k, trial)
        # folded: the case's own H is the constant (DAQP solved with it)
        hessian = case[0] if folded else None
        if trial == 0 or folded:
            want_fn = unrolled_verdict.verdict_function(nz, k, hessian)
            forms = [verdict_function(nz, k, hessian, s) for s in (ca.SX, ca.MX)]
        args = _flat(case, hessian)
        want = _bits(want_fn(*args))
        seen.add(float(want_fn(*args)[1]))
        for fn in forms:
            assert _bits(fn(*args)) == want, (trial, fn, case)
    assert seen == ({0.0, 1.0} if k < 30 else {0.0})  # both verdicts occur (many rows: 0)


@pytest.mark.parametrize("folded", [False, True])
def test_compiled_prepared_verdicts_equal_the_unrolled_one(folded):
    nz, k = 2, 17
    rng = np.random.default_rng(11 + folded)
    hessian = np.eye(nz) if folded else None
    key = None if hessian is None else hessian.tobytes()
    want_fn = unrolled_verdict.verdict_function(nz, k, hessian)
    compiled = [
        compile_native(fast._verdict_function(nz, k, key, s), CompileMode.JIT).function
        for s in (ca.SX, ca.MX)
    ]
    for trial in range(300):
        case = _case(rng, nz, k, trial)
        if folded:
            case = (hessian, *case[1:])
        args = _flat(case, hessian)
        want = _bits(want_fn(*args))
        flat = [np.ravel(a, order="F") for a in args]
        if not folded:
            flat[0] = case[0].ravel()  # PreparedQP reads H row-major (symmetric)
        z, lo, hi = case[6], case[4], case[5]
        for fn in compiled:
            verdict, clipped = fn(*flat)
            assert np.asarray(verdict).tobytes() == np.frombuffer(want).reshape(2, 1).tobytes()
            assert np.array_equal(np.asarray(clipped).ravel(), np.fmin(np.fmax(z, lo), hi),
                                  equal_nan=True)  # fmt: skip


def _c_lines(fn):
    generator = ca.CodeGenerator("verdict_size.c")
    generator.add(fn)
    return generator.dump().count("\n")


def test_the_mx_form_generates_code_that_does_not_grow_with_the_rows():
    mx = [_c_lines(fast._verdict_function(2, k, np.eye(2).tobytes(), ca.MX)) for k in (8, 512)]
    sx = [_c_lines(fast._verdict_function(2, k, np.eye(2).tobytes(), ca.SX)) for k in (8, 512)]
    assert mx[1] == mx[0]
    assert sx[1] > 20 * sx[0]  # the unrolled form grows with k (what the MX form avoids)


@pytest.mark.parametrize("nz,k", [(1, 0), (2, 5), (3, 40)])
def test_both_forms_of_the_row_violation_equal_the_unrolled_one(nz, k):
    rng = np.random.default_rng(3 * nz + k)
    At, lo, z = ca.SX.sym("At", nz, k), ca.SX.sym("blower", nz + k), ca.SX.sym("z", nz)
    want_fn = ca.Function("want", [At, lo, z], [unrolled_verdict.row_violation(At.T, lo[nz:], z)])
    forms = [violation_function(nz, k, s) for s in (ca.SX, ca.MX)]
    flat = [ca.MX.sym("At", nz * k), ca.MX.sym("blower", nz + k), ca.MX.sym("z", nz)]
    wrapped = ca.Function("flat", flat, forms[1].call([ca.reshape(flat[0], nz, k), *flat[1:]]))
    compiled = compile_native(wrapped, CompileMode.JIT).function
    for trial in range(200):
        H, f, A, c, lo_box, hi, z_val, *_ = _case(rng, nz, k, trial)
        A = A * rng.choice([1e-13, 1.0, 3.0], size=(k, 1))  # rows below the floor, unscaled ones
        args = [A.T, np.r_[lo_box, c], z_val]
        want = _bits(want_fn.call(args))
        for fn in forms:
            assert _bits(fn.call(args)) == want, (trial, fn)
        assert _bits(compiled.call([A.ravel(), *args[1:]])) == want, trial


def test_prepared_qp_compiles_the_mx_form_for_many_rows_and_sx_for_few_or_the_vm(monkeypatch):
    def form(compile, k=LOOP_ROWS):
        return fast.PreparedQP(2, k, compile=compile, hessian=np.eye(2))._check.function

    assert form("jit").is_a("MXFunction") and form("auto").is_a("MXFunction")
    assert form("jit", LOOP_ROWS - 1).is_a("SXFunction")  # a few rows: unrolled is faster
    assert form("vm").is_a("SXFunction")
    monkeypatch.setattr(fast, "find_compiler", lambda: None)  # auto then runs in the VM
    assert form("auto").is_a("SXFunction")
