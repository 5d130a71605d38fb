"""hocbf.runtime's C unit on its own (compiled here with a small wrapper, against the
CasADi wheel's DAQP as the rollout builds it) against hocbf.qp's Python outcome: it never
certifies infeasible where Python does not (closed forms with bounds up to 1e17, where the
round-off margin matters), and where both certify, its fallback input is Python's."""

import ctypes
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from hocbf.core.compiled import find_compiler
from hocbf.filters.driver import interpret
from hocbf.filters.result import OnInfeasible
from hocbf.qp import QP, QPStatus, solve_qp
from hocbf.runtime import runtime_inline

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")

INFEASIBLE = 1  # HOCBF_OUTCOME_INFEASIBLE

WRAPPER = r"""
#include <stdlib.h>
#include <string.h>
/* the whole outcome of one QP (A (k, nz) row-major, blower = [lower; c], bupper (nz + k)):
   returns the outcome's status, writes z (nz) and the least violation */
int outcome(int nz, int k, const double *H, const double *f, const double *A,
            const double *blower, const double *bupper, double *z, double *lv) {
    int m = nz + k, status;
    hocbf_solver s;
    hocbf_outcome out;
    double *d = calloc(nz * nz + 2 * nz + nz * k + 3 * m + HOCBF_AUX_DOUBLES(nz, k), 8);
    int *i = calloc(m + HOCBF_AUX_INTS(nz, k), sizeof(int));
    memset(&s, 0, sizeof s);
    s.nz = nz;
    s.k = k;
    s.main.H = d;
    s.main.f = d + nz * nz;
    s.main.A = s.main.f + nz;
    s.main.blower = s.main.A + nz * k;
    s.main.bupper = s.main.blower + m;
    s.main.x = s.main.bupper + m;
    s.main.lam = s.main.x + nz;
    s.aux = s.main.lam + m;
    s.main.sense = i;
    s.aux_int = i + m;
    if (hocbf_solver_setup(&s) < 0) {
        free(d);
        free(i);
        return -1;
    }
    memcpy(s.main.H, H, sizeof(double) * nz * nz);
    memcpy(s.main.f, f, sizeof(double) * nz);
    memcpy(s.main.bupper, bupper, sizeof(double) * m);
    hocbf_step_outcome(&s, A, blower, z, &out);
    *lv = out.least_violation;
    status = out.status;
    hocbf_solver_free(&s);
    free(d);
    free(i);
    return status;
}
"""


@pytest.fixture(scope="module")
def runtime(tmp_path_factory):
    root = Path(ca.__file__).parent
    folder = tmp_path_factory.mktemp("runtime")
    source, library = folder / "runtime.c", folder / "libruntime.so"
    source.write_text(runtime_inline() + WRAPPER)
    subprocess.run(
        [find_compiler(), "-O2", "-ffp-contract=off", "-fPIC", "-shared", str(source),
         f"-I{root / 'include'}", f"-L{root}", "-ldaqp", f"-Wl,-rpath,{root}", "-lm",
         "-o", str(library)],
        check=True,
    )  # fmt: skip
    fn = ctypes.CDLL(str(library)).outcome
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_int, ctypes.c_int] + [ctypes.c_void_p] * 7

    def call(qp: QP) -> tuple[int, np.ndarray]:
        arrays = [np.ascontiguousarray(v, dtype=float) for v in (
            qp.H, qp.q, qp.A, np.r_[qp.lower, qp.c], np.r_[qp.upper, np.full(qp.k, np.inf)],
        )]  # fmt: skip
        z, lv = np.zeros(qp.n), np.zeros(1)
        status = fn(qp.n, qp.k, *[a.ctypes.data for a in arrays], z.ctypes.data, lv.ctypes.data)
        return status, z

    return call


@pytest.mark.parametrize("k", [1, 2])
def test_the_closed_form_never_certifies_where_python_does_not(runtime, k):
    # rows at the box's reach to 1e-18..1e-6, bounds to 1e17: the round-off margin decides
    rng = np.random.default_rng(k)
    agree = 0
    for _ in range(300):
        n = int(rng.integers(1, 4))
        A = rng.standard_normal((k, n))
        A /= np.abs(A).max(axis=1, keepdims=True)
        big = 10.0 ** rng.uniform(0, 17)
        lower, upper = -big * rng.uniform(0.5, 1, n), big * rng.uniform(0.5, 1, n)
        reach = np.abs(A) @ np.maximum(-lower, upper)
        c = reach * (1 + rng.choice([-1, 1]) * 10.0 ** rng.uniform(-18, -6, k))
        qp = QP(np.eye(n), np.zeros(n), A, c, lower, upper)
        python = solve_qp(qp).status is QPStatus.INFEASIBLE
        in_c = runtime(qp)[0] == INFEASIBLE
        assert not (in_c and not python)
        agree += in_c == python
    assert agree > 200


@pytest.mark.parametrize("k", [3, 4, 6])
def test_lp_path_certifies_as_python_and_falls_back_to_its_input(runtime, k):
    rng = np.random.default_rng(10 + k)
    infeasible = 0
    for _ in range(200):
        n = int(rng.integers(2, 4))
        A = rng.standard_normal((k, n))
        A /= np.abs(A).max(axis=1, keepdims=True)
        c = rng.uniform(-1.0, 2.0, k)
        u_max = rng.uniform(0.3, 1.5, n)
        qp = QP(np.diag(rng.uniform(1, 3, n)), rng.standard_normal(n), A, c, -u_max, u_max)
        solution = solve_qp(qp)
        status, z = runtime(qp)
        assert (status == INFEASIBLE) == (solution.status is QPStatus.INFEASIBLE)
        if status == INFEASIBLE:
            infeasible += 1
            u, _ = interpret(qp, solution, OnInfeasible.FALLBACK, {})
            assert np.abs(z - u).max() <= 1e-9
    assert infeasible >= 30
