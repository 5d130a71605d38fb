"""CasADi's fmin/fmax stated inline in the generated C (core/c_source.py) give libm's
values, sign of zero included, on every pair of special values; the step's C carries the
rewrite and no call of fmin or fmax."""

import itertools

import casadi as ca
import numpy as np
import pytest

from hocbf.core.c_source import inline_min_max
from hocbf.core.compiled import CompiledFunction, find_compiler, library_path

SPECIAL = [0.0, -0.0, 1.0, -1.0, 2.5, np.nan, np.inf, -np.inf, 1e-310, -1e308]


def test_rewrite_replaces_both_helpers():
    src = "casadi_real casadi_fmin(x, y) {\n  return fmin(x, y);\n}\n  return fmax(x, y);\n"
    out = inline_min_max(src)
    assert "return fmin(" not in out and "return fmax(" not in out
    assert "(x <= y || y != y) ? x : y" in out and "(x >= y || y != y) ? x : y" in out


@pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
def test_inline_min_max_equals_libm():
    pairs = np.array(list(itertools.product(SPECIAL, repeat=2)))
    x, y = ca.SX.sym("x", len(pairs)), ca.SX.sym("y", len(pairs))
    fn = ca.Function("minmax", [x, y], [ca.fmin(x, y), ca.fmax(x, y)])
    source = library_path(fn, find_compiler())[1]
    assert "(x <= y || y != y) ? x : y" in source and "return fmin(" not in source
    compiled = CompiledFunction(fn, "jit")
    assert compiled.compiled
    compiled.inputs[0][:], compiled.inputs[1][:] = pairs[:, 0], pairs[:, 1]
    compiled.evaluate()
    # the VM's std::fmin/std::fmax (glibc's fmin/fmax, as the C called before the rewrite)
    libm = [np.asarray(v).ravel() for v in fn(pairs[:, 0], pairs[:, 1])]
    for got, want in zip(compiled.outputs, libm, strict=True):
        np.testing.assert_array_equal(got, want)
        assert np.array_equal(np.signbit(got), np.signbit(want))  # +0 and -0 too
