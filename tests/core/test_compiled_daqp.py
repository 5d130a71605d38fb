"""core.compiled builds generated code that calls DAQP (a conic node), as the rollout's
step does: DAQP flags in the build and the cache key, copies in files of their own, and
a VM check that tolerates the C code's abort only where the VM says DAQP fails."""

import casadi as ca
import numpy as np
import pytest

from hocbf.core import compiled
from hocbf.errors import CompileError

pytestmark = pytest.mark.skipif(compiled.find_compiler() is None, reason="no C compiler")


def qp_function():
    """(c) -> (z, lam_a): min 1/2 |z|^2 s.t. z >= c, -1 <= z <= 1 (DAQP fails for c > 1)."""
    c = ca.MX.sym("c")
    solver = ca.conic("one", "daqp", {"h": ca.Sparsity.diag(1), "a": ca.Sparsity.dense(1, 1)},
                      {"error_on_fail": False})  # fmt: skip
    sol = solver(h=1.0, g=0.0, a=1.0, lba=c, uba=ca.inf, lbx=-1.0, ubx=1.0)
    return ca.Function("qp", [c], [sol["x"], sol["lam_a"]])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HOCBF_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_daqp_code_is_built_with_the_wheels_daqp_and_keyed_by_its_flags(cache):
    fn = qp_function()
    path, source = compiled.library_path(fn, compiled.find_compiler())
    cflags, lflags = compiled.extra_flags(source)
    assert any("include" in f for f in cflags) and "-ldaqp" in lflags
    assert compiled.extra_flags("int main(void) { return 0; }") == ((), ())
    native = compiled.compile_native(fn, "jit", check_at=[np.array([0.5])])
    assert native.library.parent == cache
    z, lam = native.function(0.5)
    assert float(z) == pytest.approx(0.5) and float(lam) == pytest.approx(-0.5)
    # another copy and another driver are other files; the same code is found again
    copy = compiled.compile_native(fn, "jit", check_at=[np.array([0.5])], copy=1)
    driver = compiled.compile_native(fn, "jit", check_at=[np.array([0.5])], driver="\n")
    assert len({native.library, copy.library, driver.library}) == 3
    assert compiled.library_path(fn, compiled.find_compiler())[0].name == native.library.name


def test_an_abort_passes_the_check_only_where_the_vm_says_daqp_fails(cache):
    fn = qp_function()
    infeasible = [np.array([2.0])]  # z >= 2 in [-1, 1]: the C code aborts
    with pytest.raises(CompileError, match="failed where the VM did not"):
        compiled.compile_native(fn, "jit", check_at=infeasible)

    def vm_says_infeasible(want):
        z = want[0][0]
        return bool(z < 2.0 - 1e-6 or abs(z) > 1.0 + 1e-6)  # violates the row or the box

    native = compiled.compile_native(
        fn, "jit", check_at=infeasible, failure_expected=vm_says_infeasible
    )
    assert native is not None
    with pytest.raises(CompileError, match="failed where the VM did not"):
        compiled.compile_native(fn, "jit", check_at=infeasible, failure_expected=lambda want: False)
