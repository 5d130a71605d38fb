"""The numeric driver's step as one C call: the step Function, DAQP and the verdict
(docs/performance.md).

Evaluating the step, calling DAQP and evaluating the verdict of :mod:`hocbf.qp.measure`
from Python costs three foreign calls and their glue, about 4 us a step whatever the QP's
size (the Panda's QP (55): 8.6 us against 4.8 us for ``daqp.solve``). Here one small C
function makes the same three calls on the same buffers, in the same order and with the
same tests as :meth:`hocbf.filters.driver.StepDriver.solve`, and returns what that method
branches on; everything it does not trust goes back to the Python path (verify, fallback,
FAILED), which reads the buffers the call left. The C function is compiled into the step's
own library (:func:`hocbf.core.compiled.compile_native`'s ``driver`` and ``extra``), the
step checked against the VM as always and the verdict's copy too; DAQP is the Python
package's ``daqp_quadprog`` through :mod:`hocbf.qp.daqp_direct`'s structs, so the answers
are those of the Python path, bit for bit.
"""

from __future__ import annotations

import ctypes
import functools
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.compiled import CompiledFunction, check_extra
from hocbf.qp.daqp_direct import _Result, direct_library

# what hocbf_fused_step returns (the overlap flag added as OVERLAP)
TRUSTED, NON_FINITE, NOT_ACTIVE, UNTRUSTED, OVERLAP = 0, 1, 2, 3, 8
FAILED_CALL = -1  # a generated function reported an error: the Python path runs instead

_GLUE = r"""
typedef void (*hocbf_quadprog_t)(void *, void *, void *);
typedef struct {
    const casadi_real **arg; casadi_real **res; casadi_int *iw; casadi_real *w;
    const casadi_real **varg; casadi_real **vres; casadi_int *viw; casadi_real *vw;
    hocbf_quadprog_t quadprog; void *result, *problem, *settings;
    const int *exitflag;
    const casadi_real *mode, *flags, *verdict;
} hocbf_fused_t;

/* StepDriver.solve's tests in its order: finite data, a QP to solve, DAQP's exit flag,
 * the verdict (NaN compares as there: a NaN flag is not < 0.5, not > 0.5). */
CASADI_SYMBOL_EXPORT int hocbf_fused_step(hocbf_fused_t *c) {
    int overlap;
    if (hocbf_fn(c->arg, c->res, c->iw, c->w, 0)) return -1;
    overlap = c->flags[0] > 0.5 ? 8 : 0;
    if (c->flags[1] < 0.5) return 1 | overlap;
    if (c->mode[0] < 0.5) return 2 | overlap;
    c->quadprog(c->result, c->problem, c->settings);
    if (*c->exitflag <= 0) return 3 | overlap;
    if (@VERDICT@(c->varg, c->vres, c->viw, c->vw, 0)) return -1;
    return (c->verdict[1] > 0.5 ? 0 : 3) | overlap;
}
"""


def glue(verdict: ca.Function) -> str:
    """The C of ``hocbf_fused_step`` for a library holding ``verdict`` as an extra."""
    return _GLUE.replace("@VERDICT@", verdict.name())


def _pointers(size: int, arrays: tuple[np.ndarray, ...]) -> Any:
    """A C array of ``size`` pointers (CasADi's arg/res), the first at ``arrays``."""
    table = (ctypes.c_void_p * max(size, len(arrays)))()
    for i, arr in enumerate(arrays):
        table[i] = arr.ctypes.data
    return table


class FusedStep:
    """``hocbf_fused_step`` bound to a step's buffers and a prepared QP's.

    Args:
        fn: the step's :class:`CompiledFunction`, compiled with :func:`glue` as its driver
            and the QP's verdict Function as its extra (its outputs: H, f, A, blower,
            bupper, mode, u_pass, flags, diag, the prepared QP's buffers first).
        qp: the :class:`~hocbf.qp.fast.PreparedQP` (rows scaled by the step, DAQP direct).

    Calling it returns one of TRUSTED, NON_FINITE, NOT_ACTIVE, UNTRUSTED (plus OVERLAP
    where the step's overlap flag is set) or FAILED_CALL.
    """

    def __init__(self, fn: CompiledFunction, qp: Any) -> None:
        native, direct, lib = fn.native, qp._direct, direct_library()
        if native is None or direct is None or lib is None or qp._prepare is not None:
            raise ValueError("the fused step needs compiled code, DAQP direct and scaled rows")
        check = qp._check
        check_extra(native, check.function)
        self._keep: list[Any] = [fn, qp, direct]
        tables = []
        # work sizes: the larger of the Function's and its library entry's (hocbf_fn wraps
        # the step; the external reports the generated code's own)
        entries = ((fn, (fn.function, native.function)), (check, (check.function,)))
        for compiled, fns in entries:
            arg = _pointers(max(f.sz_arg() for f in fns), compiled.inputs)
            res = _pointers(max(f.sz_res() for f in fns), compiled.outputs)
            iw = np.zeros(max(1, *(f.sz_iw() for f in fns)), dtype=np.int64)
            w = np.zeros(max(1, *(f.sz_w() for f in fns)))
            self._keep += [arg, res, iw, w]
            tables += [ctypes.addressof(arg), ctypes.addressof(res), iw.ctypes.data,
                       w.ctypes.data]  # fmt: skip
        result = direct._result
        quadprog = ctypes.cast(lib.daqp_quadprog, ctypes.c_void_p).value
        exitflag = ctypes.addressof(result) + _Result.exitflag.offset
        mode, flags = fn.outputs[5], fn.outputs[7]
        self._ctx = (ctypes.c_void_p * 16)(
            *tables, quadprog, ctypes.addressof(result), ctypes.addressof(direct._problem),
            ctypes.addressof(direct._settings), exitflag, mode.ctypes.data, flags.ctypes.data,
            check.outputs[0].ctypes.data,
        )  # fmt: skip
        library = ctypes.PyDLL(str(native.load_path))  # no GIL release: a short C call
        entry = library.hocbf_fused_step
        entry.restype, entry.argtypes = ctypes.c_int, [ctypes.c_void_p]
        self._keep.append(library)
        self.call = functools.partial(entry, ctypes.addressof(self._ctx))
