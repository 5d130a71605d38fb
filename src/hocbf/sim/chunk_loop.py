"""The compiled rollout's chunk as a C loop over the compiled closed-loop step.

CasADi's ``mapaccum`` over an external Function costs about 0.35 us per step on top of
the step itself (its virtual machine sets up each call); a C loop in the same library
as the step (built by :mod:`hocbf.core.compiled`, so the same flags, cache and checks)
calls the step directly. It also stops after the first step the rollout cannot trust,
so no step beyond it is computed.

With a filter the loop calls the step's two halves, ``hocbf_pre`` (controller and the
filter's QP data) and ``hocbf_post`` (verdict, clip, diagnostics, RK4), and in between
the QP's outcome as :mod:`hocbf.runtime` states it in C for the export too
(``hocbf_step_outcome``: DAQP's cold solve, the verdict, the certificate of
infeasibility and the least-violation fallback of :mod:`hocbf.qp`), on DAQP problems set
up once per chunk: CasADi's ``conic`` node sets DAQP up and frees it at every call
(allocations and timers, about a fifth of the step). Each solve is a cold start (working
set and factor reset), as the conic's fresh setup and Python's ``daqp.solve`` are; the
rollout checks the loop against the VM's conic step. A verified optimum goes through
``hocbf_post`` (residual and KKT checks of :mod:`hocbf.qp.measure`); a QP the runtime
certifies infeasible gets its least-violation point
(:func:`hocbf.qp.closest_least_violation` in C), which ``hocbf_post_fallback`` checks as
that function does (Verdict.FALLBACK, the loop goes on); anything else (the runtime's
FAILED, where Python retries DAQP on rescaled data) goes to Python.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from hocbf.core.compiled import SYMBOL
from hocbf.runtime import runtime_inline

FALLBACK_IN_C = True
"""Whether the C loop keeps a certified-infeasible step's fallback (read at each chunk);
False hands every such step to Python (the tests' switch for the Python path)."""

_TEMPLATE = """
/* hocbf rollout chunk: `length` closed-loop steps, (x, z) carried from row to row of
   X (length, n_x) and Z (length, n_z), inputs W (length, n_w), outputs OUT (length, n_o).
   Stops after the first step whose verdict (OUT column `verdict`) is not 0, or whose call
   fails: that row then gets verdict UNVERIFIED and a NaN state. Returns the number of
   rows written (`fallback` is the filtered loop's; no QP here). */
CASADI_SYMBOL_EXPORT long long hocbf_chunk(long long length, const casadi_real* x0,
    const casadi_real* z0, const casadi_real* W, casadi_real* X, casadi_real* Z,
    casadi_real* OUT, int fallback) {
  /* lower case: DAQP's headers define NX and others as macros */
  const long long n_x = %(nx)d, n_z = %(nz)d, n_w = %(nw)d, n_o = %(no)d;
  const long long verdict = %(verdict)d;
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  long long j, i;
  (void)fallback;
  %(symbol)s_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  {
    const casadi_real* arg[sz_arg > 3 ? sz_arg : 3];
    casadi_real* res[sz_res > 3 ? sz_res : 3];
    casadi_int iw[sz_iw > 0 ? sz_iw : 1];
    casadi_real w[sz_w > 0 ? sz_w : 1];
    for (j = 0; j < length; ++j) {
      arg[0] = j ? X + (j - 1) * n_x : x0;
      arg[1] = j ? Z + (j - 1) * n_z : z0;
      arg[2] = W + j * n_w;
      res[0] = X + j * n_x;
      res[1] = Z + j * n_z;
      res[2] = OUT + j * n_o;
      if (%(symbol)s(arg, res, iw, w, 0)) {
        for (i = 0; i < n_x; ++i) X[j * n_x + i] = NAN;
        OUT[j * n_o + verdict] = %(unverified)d;
        return j + 1;
      }
      if (OUT[j * n_o + verdict] != 0) return j + 1;
    }
  }
  return length;
}
"""


_QP_TEMPLATE = """
#include <string.h>

/* hocbf rollout chunk with a filter: per step hocbf_pre -> the QP's outcome (hocbf.runtime's
   hocbf_step_outcome, as the export calls it: cold DAQP solve, verdict, certificate and
   least-violation fallback) -> hocbf_post, the rows as in the plain loop. The runtime's
   DAQP problems (the QP, the relaxed QP and the least-violation LP) are set up once per
   call. A verified optimum goes through hocbf_post (residual and KKT checks); with
   `fallback` a certified-infeasible QP's least-violation point through hocbf_post_fallback
   (closest_least_violation's checks: Verdict.FALLBACK, the loop goes on); anything else
   (FAILED: Python retries it) stops the chunk there, unverified. Returns the rows written. */
CASADI_SYMBOL_EXPORT long long hocbf_chunk(long long length, const casadi_real* x0,
    const casadi_real* z0, const casadi_real* W, casadi_real* X, casadi_real* Z,
    casadi_real* OUT, int fallback) {
  /* lower case: DAQP's headers define NX and others as macros */
  const long long n_x = %(nx)d, n_z = %(nz)d, n_w = %(nw)d, n_o = %(no)d;
  const long long verdict = %(verdict)d;
  static const double hessian[%(nq)d * %(nq)d] = {%(hessian)s};
  casadi_int s_arg, s_res, s_iw, s_w, a2, r2, i2, w2;
  long long j, i;
  double u_nom[%(q)d], hq[%(nq)d * %(nq)d], f[%(nq)d], At[%(nqk1)d], bl[%(nq)d + %(k)d];
  double bu[%(nq)d + %(k)d], use_qp, u_pass[%(q)d], flags[2], diag[%(d1)d];
  double H[%(nq)d * %(nq)d], A[%(nqk1)d], fs[%(nq)d], bls[%(nq)d + %(k)d];
  double bus[%(nq)d + %(k)d], zq[%(nq)d], lam[%(nq)d + %(k)d], z_out[%(nq)d], s_lv;
  double aux[HOCBF_AUX_DOUBLES(%(nq)d, %(k)d)];
  int aux_int[HOCBF_AUX_INTS(%(nq)d, %(k)d)], sense[%(nq)d + %(k)d];
  hocbf_solver solver;
  hocbf_outcome outcome;
  hocbf_pre_work(&s_arg, &s_res, &s_iw, &s_w);
  hocbf_post_work(&a2, &r2, &i2, &w2);
  s_arg = s_arg > a2 ? s_arg : a2;
  s_res = s_res > r2 ? s_res : r2;
  s_iw = s_iw > i2 ? s_iw : i2;
  s_w = s_w > w2 ? s_w : w2;
  hocbf_post_fallback_work(&a2, &r2, &i2, &w2);
  s_arg = s_arg > a2 ? s_arg : a2;
  s_res = s_res > r2 ? s_res : r2;
  s_iw = s_iw > i2 ? s_iw : i2;
  s_w = s_w > w2 ? s_w : w2;
  memset(&solver, 0, sizeof solver);
  solver.nz = %(nq)d;
  solver.k = %(k)d;
  solver.rows_scaled = 1; /* hocbf_pre writes unit rows */
  solver.main.H = H;
  solver.main.f = fs;
  solver.main.A = A;
  solver.main.blower = bls;
  solver.main.bupper = bus;
  solver.main.x = zq;
  solver.main.lam = lam;
  solver.main.sense = sense;
  solver.aux = aux;
  solver.aux_int = aux_int;
  if (hocbf_solver_setup(&solver) < 0) { /* nothing computed: let Python do it */
    for (i = 0; i < n_x; ++i) X[i] = NAN;
    OUT[verdict] = %(unverified)d;
    return 1;
  }
  memcpy(H, hessian, sizeof H);
  {
    const casadi_real* arg[s_arg > 14 ? s_arg : 14];
    casadi_real* res[s_res > 11 ? s_res : 11];
    casadi_int iw[s_iw > 0 ? s_iw : 1];
    casadi_real w[s_w > 0 ? s_w : 1];
    for (j = 0; j < length; ++j) {
      const casadi_real* x = j ? X + (j - 1) * n_x : x0;
      arg[0] = x;
      arg[1] = j ? Z + (j - 1) * n_z : z0;
      arg[2] = W + j * n_w;
      res[0] = u_nom; res[1] = Z + j * n_z; res[2] = hq; res[3] = f; res[4] = At;
      res[5] = bl; res[6] = bu; res[7] = &use_qp; res[8] = u_pass; res[9] = flags;
      res[10] = diag;
      if (hocbf_pre(arg, res, iw, w, 0)) goto failed;
      memcpy(fs, f, sizeof fs);
      memcpy(bus, bu, sizeof bus);
      hocbf_step_outcome(&solver, At, bl, z_out, &outcome);
      arg[0] = x; arg[1] = W + j * n_w; arg[2] = u_nom; arg[3] = f; arg[4] = At;
      arg[5] = bl; arg[6] = bu; arg[7] = &use_qp; arg[8] = u_pass; arg[9] = flags;
      arg[10] = diag; arg[11] = zq; arg[12] = lam + %(nq)d; arg[13] = lam;
      res[0] = X + j * n_x;
      res[1] = OUT + j * n_o;
      if (outcome.status == HOCBF_OUTCOME_OPTIMAL && outcome.daqp_exitflag == EXIT_OPTIMAL) {
        if (hocbf_post(arg, res, iw, w, 0)) goto failed;
      } else if (fallback && outcome.status == HOCBF_OUTCOME_INFEASIBLE && use_qp > 0.5 &&
                 flags[1] > 0.5) {
        /* the least-violation point, checked as closest_least_violation does */
        s_lv = outcome.least_violation;
        arg[11] = z_out;
        arg[12] = &s_lv;
        if (hocbf_post_fallback(arg, res, iw, w, 0)) goto failed;
      } else {
        goto failed;
      }
      /* a fallback step (Verdict.FALLBACK) is trusted: the chunk goes on */
      if (OUT[j * n_o + verdict] != 0 && OUT[j * n_o + verdict] != %(fallback_code)d) {
        ++j;
        goto done;
      }
    }
  }
  goto done;
failed:
  for (i = 0; i < n_x; ++i) X[j * n_x + i] = NAN;
  OUT[j * n_o + verdict] = %(unverified)d;
  ++j;
done:
  hocbf_solver_free(&solver);
  return j;
}
"""


def loop_source(nx: int, nz: int, nw: int, no: int, verdict: int, unverified: int) -> str:
    """The C of ``hocbf_chunk`` for a step with these sizes (appended to its library)."""
    values = dict(nx=nx, nz=nz, nw=nw, no=no, verdict=verdict, unverified=unverified)
    return "\n#include <math.h>\n" + _TEMPLATE % dict(values, symbol=SYMBOL)


def qp_loop_source(
    sizes: tuple[int, int, int, int],
    verdict: int,
    unverified: int,
    q: int,
    hessian: np.ndarray,
    k: int,
    n_diag: int,
    fallback_code: int,
) -> str:
    """The C of ``hocbf_chunk`` calling ``hocbf_pre``, the runtime's step outcome and
    ``hocbf_post`` or ``hocbf_post_fallback`` (a filter's step: QP over nq = len(hessian)
    variables with k rows, q inputs, n_diag diagnostics; a certified-infeasible step's
    verdict ``fallback_code`` does not stop the loop)."""
    nq = hessian.shape[0]
    values = dict(
        nx=sizes[0], nz=sizes[1], nw=sizes[2], no=sizes[3], verdict=verdict,
        unverified=unverified, q=q, d1=max(1, n_diag), nq=nq, k=k, nqk1=max(1, nq * k),
        fallback_code=fallback_code,
        hessian=", ".join(repr(float(v)) for v in hessian.reshape(-1)),
    )  # fmt: skip
    return "\n#include <math.h>\n" + runtime_inline() + _QP_TEMPLATE % values


class LoopCall:
    """Call ``hocbf_chunk`` of ``library`` like a :class:`BufferedCall` of one run.

    Thread-safe, with no lock: the loop keeps its state on the caller's stack and in
    DAQP workspaces of its own (no static memory), and ctypes releases the GIL during
    the call, so runs in several Python threads proceed in parallel.
    """

    def __init__(self, library: Path, sizes: tuple[int, int, int, int]):
        self._lib = ctypes.CDLL(str(library))
        fn = self._lib.hocbf_chunk
        fn.restype = ctypes.c_longlong
        fn.argtypes = [ctypes.c_longlong] + [ctypes.c_void_p] * 6 + [ctypes.c_int]
        self._fn = fn
        self.nx, self.nz, self.nw, self.no = sizes

    def __call__(
        self, x0: np.ndarray, z0: np.ndarray, W: np.ndarray
    ) -> tuple[list[np.ndarray], bool]:
        """([X, Z, OUT] of the rows written (at most len(W)), True)."""
        x0 = np.ascontiguousarray(x0, dtype=float).reshape(-1)
        z0 = np.ascontiguousarray(z0, dtype=float).reshape(-1)
        W = np.ascontiguousarray(W, dtype=float)
        length = W.shape[0]
        if x0.size != self.nx or z0.size != self.nz or W.shape[1:] != (self.nw,):
            raise ValueError(
                f"hocbf_chunk needs x0 ({self.nx},), z0 ({self.nz},), W (L, {self.nw}); got "
                f"{x0.shape}, {z0.shape}, {W.shape}"
            )
        X, Z = np.empty((length, self.nx)), np.empty((length, self.nz))
        OUT = np.empty((length, self.no))
        pointers = [a.ctypes.data for a in (x0, z0, W, X, Z, OUT)]
        rows = int(self._fn(length, *pointers, FALLBACK_IN_C))
        return [X[:rows], Z[:rows], OUT[:rows]], True
