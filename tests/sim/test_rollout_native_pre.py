"""The rollout's C loop reads the filter's step as ``step.native`` (the parts' outputs
copied as blocks): its first half must equal the SX half it replaces bit for bit."""

import casadi as ca
import numpy as np
import pytest

import hocbf
from hocbf.bench.studies import ring_barriers
from hocbf.controllers import PID
from hocbf.core.compiled import CompileMode, compile_native
from hocbf.filters import step as filter_step
from hocbf.sim import compiled_step


def _steps(monkeypatch, make, n):
    system, barriers = ring_barriers(n)
    box = hocbf.InputBounds([-2.0, -2.0], [2.0, 2.0])
    flt = make(system, barriers, box, compile="vm")
    pid = PID(lambda t: (np.array([4.0, 0.1]), np.zeros(2)), [1.0] * 2, [0.1] * 2, [1.5] * 2,
              box)  # fmt: skip
    with monkeypatch.context() as m:  # loops and block copies for any number of rows
        m.setattr(compiled_step, "LOOP_ROWS", 0)
        m.setattr(filter_step, "LOOP_ROWS", 0)
        native = compiled_step.compile_step(system, pid, flt, 0.01, CompileMode.VM)
        m.setattr(compiled_step, "_native_pre", lambda pre, *args: pre)
        plain = compiled_step.compile_step(system, pid, flt, 0.01, CompileMode.VM)
    return native, plain


def test_a_step_with_few_rows_keeps_the_unrolled_sx_halves():
    system, barriers = ring_barriers(6)
    box = hocbf.InputBounds([-2.0, -2.0], [2.0, 2.0])
    flt = hocbf.HOCBFFilter(system, barriers, box, compile="vm")
    pid = PID(lambda t: (np.array([4.0, 0.1]), np.zeros(2)), [1.0] * 2, [0.1] * 2, [1.5] * 2,
              box)  # fmt: skip
    few = compiled_step.compile_step(system, pid, flt, 0.01, CompileMode.VM)
    assert flt.step.k < compiled_step.LOOP_ROWS and flt.step.native is not None
    assert flt.step.c_function is flt.step.function  # every C driver gets the SX step
    assert all(fn.is_a("SXFunction") for fn in (few.pre, few.post, few.post_fallback))


@pytest.mark.parametrize("make", [hocbf.HOCBFFilter, hocbf.FeasibilityGuaranteedFilter])
def test_native_pre_equals_the_sx_pre_bitwise(monkeypatch, make):
    native, plain = _steps(monkeypatch, make, 6)
    assert native.pre.is_a("MXFunction") and plain.pre.is_a("SXFunction")
    compiled = compile_native(native.pre, CompileMode.JIT).function
    rng = np.random.default_rng(5)
    w0 = compiled_step._default_inputs(native)
    for trial in range(150):
        x = np.r_[rng.uniform(-3.5, 3.5, 2), rng.uniform(-2, 2, 2)]
        if trial % 10 == 0:
            x[rng.integers(4)] = rng.choice([np.nan, np.inf])  # non-finite QP data
        args = [x, rng.standard_normal(2), w0 + (trial % 3 == 0) * rng.normal(0, 0.1, w0.size)]
        want = [np.asarray(v).tobytes() for v in plain.pre.call(args)]
        for fn in (native.pre, compiled):
            assert [np.asarray(v).tobytes() for v in fn.call(args)] == want, trial


@pytest.mark.parametrize("make", [hocbf.HOCBFFilter, hocbf.FeasibilityGuaranteedFilter])
def test_the_c_loops_post_halves_equal_the_vm_ones_bitwise(monkeypatch, make):
    native, _ = _steps(monkeypatch, make, 5)
    n, _, p, _ = native.sizes
    args = (ring_barriers(1)[0], native.step, n, p, p - native.n_filter_inputs, 2, 0.01)
    vm = compiled_step.post_functions(*args)[:2]
    loops = compiled_step.post_functions(*args, True)[:2]
    assert all(fn.is_a("MXFunction") for fn in loops)
    rng = np.random.default_rng(9)
    for want_fn, fn in zip(vm, loops, strict=True):
        flat = [ca.MX.sym(f"v{i}", fn.nnz_in(i)) for i in range(fn.n_in())]
        shaped = [ca.reshape(v, fn.size_in(i)) for i, v in enumerate(flat)]
        compiled = compile_native(ca.Function("flat", flat, fn.call(shaped)), CompileMode.JIT)
        compiled = compiled.function
        for trial in range(100):
            values = [rng.standard_normal(fn.nnz_in(i)) for i in range(fn.n_in())]
            values[7] = np.array([float(trial % 4 != 0)])  # use_qp
            values[9] = np.array([0.0, float(trial % 7 != 0)])  # flags: finite or not
            if trial % 5 == 0:
                values[rng.integers(len(values))][0] = rng.choice([np.nan, np.inf, -0.0])
            shaped = [np.reshape(v, fn.size_in(i), order="F") for i, v in enumerate(values)]
            want = [np.asarray(v).tobytes() for v in want_fn.call(shaped)]
            assert [np.asarray(v).tobytes() for v in fn.call(shaped)] == want, trial
            assert [np.asarray(v).tobytes() for v in compiled.call(values)] == want, trial
