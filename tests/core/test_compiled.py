"""CompiledFunction: C and VM evaluations agree, the disk cache is reused, bad use is an error."""

import casadi as ca
import numpy as np
import pytest

from hocbf.core import compiled
from hocbf.core.compiled import CompiledFunction, CompileError, CompileMode

X = ca.SX.sym("x", 3)
Y = ca.SX.sym("y")
FUNCTION = ca.Function("f", [X, Y], [ca.sin(X) * Y, ca.vertcat(ca.sum1(X), ca.fmax(X[0], Y))])
HAS_CC = compiled.find_compiler() is not None


def evaluate(fn, x, y):
    fn.inputs[0][:] = x
    fn.inputs[1][:] = y
    fn.evaluate()
    return [out.copy() for out in fn.outputs]


@pytest.mark.parametrize("mode", ["vm", "auto"])
def test_buffers_give_the_function_value(mode, tmp_path, monkeypatch):
    monkeypatch.setenv("HOCBF_CACHE_DIR", str(tmp_path))
    fn = CompiledFunction(FUNCTION, mode)
    for x, y in [([1.0, 2.0, 3.0], 2.0), ([-0.5, 0.0, 4.0], -1.0)]:
        want = [np.asarray(v).ravel() for v in FUNCTION(x, y)]
        for got, w in zip(evaluate(fn, x, y), want, strict=True):
            np.testing.assert_allclose(got, w, rtol=1e-14)


@pytest.mark.skipif(not HAS_CC, reason="no C compiler")
def test_jit_compiles_once_and_reuses_the_cached_library(tmp_path, monkeypatch):
    monkeypatch.setenv("HOCBF_CACHE_DIR", str(tmp_path))
    first = CompiledFunction(FUNCTION, "jit")
    libraries = sorted(tmp_path.glob("*.so"))
    assert first.compiled and len(libraries) == 1
    mtime = libraries[0].stat().st_mtime_ns
    second = CompiledFunction(FUNCTION, "jit")
    assert second.compiled and sorted(tmp_path.glob("*.so")) == libraries
    assert libraries[0].stat().st_mtime_ns == mtime
    same = evaluate(first, [1, 2, 3], 2)[0], evaluate(second, [1, 2, 3], 2)[0]
    np.testing.assert_array_equal(*same)


@pytest.mark.skipif(not HAS_CC, reason="no C compiler")
def test_a_corrupted_cache_entry_is_caught_by_the_check(tmp_path, monkeypatch):
    monkeypatch.setenv("HOCBF_CACHE_DIR", str(tmp_path))
    CompiledFunction(FUNCTION, "jit")
    (library,) = tmp_path.glob("*.so")
    other = ca.Function("g", [X, Y], [ca.cos(X) * Y, ca.vertcat(ca.sum1(X), Y)])
    CompiledFunction(other, "jit")
    (other_library,) = set(tmp_path.glob("*.so")) - {library}
    library.write_bytes(other_library.read_bytes())  # stale code under the right name
    with pytest.raises(CompileError, match="differs from the virtual machine"):
        CompiledFunction(FUNCTION, "jit")
    with pytest.warns(RuntimeWarning, match="virtual machine"):
        fallback = CompiledFunction(FUNCTION, "auto")
    assert not fallback.compiled


def test_missing_compiler_is_an_error_for_jit_and_a_warning_for_auto(monkeypatch):
    monkeypatch.setattr(compiled, "find_compiler", lambda: None)
    with pytest.raises(CompileError, match="no C compiler"):
        CompiledFunction(FUNCTION, "jit")
    with pytest.warns(RuntimeWarning):
        assert not CompiledFunction(FUNCTION, "auto").compiled


def test_bad_mode_and_bad_buffers_are_clear_errors():
    with pytest.raises(ValueError, match="compile must be one of"):
        CompiledFunction(FUNCTION, "fast")
    with pytest.raises(ValueError, match="buffer 0 must be a C-contiguous float64 array of 3"):
        CompiledFunction(FUNCTION, "vm", inputs=(np.zeros(4),))
    sparse = ca.Function("s", [X], [ca.SX(ca.Sparsity.diag(3))])
    with pytest.raises(ValueError, match="output 0 must be dense"):
        CompiledFunction(sparse, "vm")
    assert CompileMode.parse("vm") is CompileMode.VM


def test_given_output_buffers_are_written_in_place():
    out = np.zeros(3)
    fn = CompiledFunction(FUNCTION, "vm", outputs=(out,))
    evaluate(fn, [0.0, 0.0, np.pi / 2], 3.0)
    np.testing.assert_allclose(out, [0.0, 0.0, 3.0], atol=1e-15)


def test_compile_error_is_the_one_error_of_hocbf_errors():
    import hocbf
    from hocbf import errors

    assert CompileError is errors.CompileError is hocbf.CompileError
    assert issubclass(CompileError, errors.HocbfError) and issubclass(CompileError, RuntimeError)
    assert issubclass(errors.NotCompilableError, TypeError)  # "no symbolic form" stays apart


@pytest.mark.skipif(not HAS_CC, reason="no C compiler")
def test_a_library_checked_in_this_process_is_not_checked_again_until_it_changes(
    tmp_path, monkeypatch
):
    monkeypatch.setenv("HOCBF_CACHE_DIR", str(tmp_path))
    checks = []
    real = compiled._check_against_vm
    monkeypatch.setattr(compiled, "_check_against_vm", lambda *a: checks.append(1) or real(*a))
    fn = ca.Function("h", [X, Y], [ca.sin(X) * Y, ca.vertcat(ca.sum1(X), Y)])
    CompiledFunction(fn, "jit")
    CompiledFunction(fn, "jit")  # the same Function and file: no second check
    assert len(checks) == 1
    (library,) = tmp_path.glob("*.so")
    library.write_bytes(library.read_bytes() + b"\0")  # changed on disk: checked afresh
    CompiledFunction(fn, "jit")
    assert len(checks) == 2
