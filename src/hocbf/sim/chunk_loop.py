"""The compiled rollout's chunk as a C loop over the compiled closed-loop step.

CasADi's ``mapaccum`` over an external Function costs about 0.35 us per step on top of
the step itself (its virtual machine sets up each call); a C loop in the same library
as the step (built by :mod:`hocbf.core.compiled`, so the same flags, cache and checks)
calls the step directly. It also stops after the first step the rollout cannot trust,
so no step beyond it is computed, and reports a step whose generated code aborted (DAQP
failure) as an unverified one instead of losing the chunk.
"""

from __future__ import annotations

import ctypes
import threading
from pathlib import Path

import numpy as np

from hocbf.core.compiled import SYMBOL

_TEMPLATE = """
/* hocbf rollout chunk: `length` closed-loop steps, (x, z) carried from row to row of
   X (length, n_x) and Z (length, n_z), inputs W (length, n_w), outputs OUT (length, n_o).
   Stops after the first step whose verdict (OUT column `verdict`) is not 0, or whose call
   fails: that row then gets verdict UNVERIFIED and a NaN state. Returns the number of
   rows written. */
CASADI_SYMBOL_EXPORT long long hocbf_chunk(long long length, const casadi_real* x0,
    const casadi_real* z0, const casadi_real* W, casadi_real* X, casadi_real* Z,
    casadi_real* OUT) {
  /* lower case: DAQP's headers define NX and others as macros */
  const long long n_x = %(nx)d, n_z = %(nz)d, n_w = %(nw)d, n_o = %(no)d;
  const long long verdict = %(verdict)d;
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  long long j, i;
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


def loop_source(nx: int, nz: int, nw: int, no: int, verdict: int, unverified: int) -> str:
    """The C of ``hocbf_chunk`` for a step with these sizes (appended to its library)."""
    values = dict(nx=nx, nz=nz, nw=nw, no=no, verdict=verdict, unverified=unverified)
    return "\n#include <math.h>\n" + _TEMPLATE % dict(values, symbol=SYMBOL)


class LoopCall:
    """Call ``hocbf_chunk`` of ``library`` like a :class:`BufferedCall` of one run.

    ``lock`` serialises calls into the library (its DAQP node keeps static memory);
    ctypes releases the GIL during the call.
    """

    def __init__(self, library: Path, sizes: tuple[int, int, int, int], lock: threading.Lock):
        self._lib = ctypes.CDLL(str(library))
        fn = self._lib.hocbf_chunk
        fn.restype = ctypes.c_longlong
        fn.argtypes = [ctypes.c_longlong] + [ctypes.c_void_p] * 6
        self._fn, self._lock = fn, lock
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
        with self._lock:
            rows = int(self._fn(length, *pointers))
        return [X[:rows], Z[:rows], OUT[:rows]], True
