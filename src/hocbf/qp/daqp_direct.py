"""DAQP's C entry ``daqp_quadprog`` called through ctypes on arrays we own.

``daqp.solve`` spends 3-4 us per call in its Python layer (argument handling, a fresh
result array and dict) around 0.5-1 us of C work; this call costs about 1 us. It relies on
the C layout of DAQP's ``DAQPProblem`` and ``DAQPResult`` structs, so it is used only for
DAQP versions whose layout was checked (:data:`CHECKED_VERSIONS`) and only after a probe
QP gives the same answer as ``daqp.solve``; otherwise :func:`direct_solver` returns None
and callers use ``daqp.solve``. Set ``HOCBF_DAQP_DIRECT=0`` to disable it.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.metadata
import os

import numpy as np

CHECKED_VERSIONS = ("0.11.0",)
# Trailing room after the known fields: a later version that appends a field finds it zero.
_PAD = 256


class _Problem(ctypes.Structure):
    _fields_ = [
        ("n", ctypes.c_int),
        ("m", ctypes.c_int),
        ("ms", ctypes.c_int),
        ("H", ctypes.c_void_p),
        ("f", ctypes.c_void_p),
        ("A", ctypes.c_void_p),
        ("bupper", ctypes.c_void_p),
        ("blower", ctypes.c_void_p),
        ("sense", ctypes.c_void_p),
        ("break_points", ctypes.c_void_p),
        ("nh", ctypes.c_int),
        ("problem_type", ctypes.c_int),
        ("_pad", ctypes.c_char * _PAD),
    ]


class _Result(ctypes.Structure):
    _fields_ = [
        ("x", ctypes.c_void_p),
        ("lam", ctypes.c_void_p),
        ("fval", ctypes.c_double),
        ("soft_slack", ctypes.c_double),
        ("exitflag", ctypes.c_int),
        ("iter", ctypes.c_int),
        ("nodes", ctypes.c_int),
        ("solve_time", ctypes.c_double),
        ("setup_time", ctypes.c_double),
        ("_pad", ctypes.c_char * _PAD),
    ]


class DirectDaqp:
    """``daqp_quadprog`` bound to fixed arrays: call it, read ``exitflag``, ``x`` and ``lam``.

    Args (all kept alive here; write them in place, never rebind):
        H (n, n), f (n,), A (k, n) C-contiguous; bupper, blower (n + k,); sense (n + k,)
        intc; x (n,) receives the point; lam (n + k,) the multipliers (box first; None:
        an array of its own).
    """

    def __init__(self, lib: ctypes.CDLL, H, f, A, bupper, blower, sense, x, lam=None) -> None:
        n, k = A.shape[1], A.shape[0]
        self._arrays = (H, f, A, bupper, blower, sense, x)
        sizes = (n * n, n, n * k, n + k, n + k, n + k, n)
        for arr, size, dtype in zip(
            self._arrays, sizes, [np.float64] * 5 + [np.intc, np.float64], strict=True
        ):
            if arr.dtype != dtype or arr.size != size or not arr.flags.c_contiguous:
                raise ValueError(
                    f"DAQP arrays must be C-contiguous {np.dtype(dtype)} of sizes {sizes}, got "
                    f"{arr.dtype} of size {arr.size}"
                )
        if lam is None:
            lam = np.zeros(n + k)
        elif lam.dtype != np.float64 or lam.size != n + k or not lam.flags.c_contiguous:
            raise ValueError(f"lam must be C-contiguous float64 of size {n + k}")
        self.lam = self._lam = lam
        self._settings = (ctypes.c_char * 1024)()
        lib.daqp_default_settings(self._settings)
        problem = _Problem(n=n, m=n + k, ms=n, nh=0, problem_type=0)
        for name, arr in zip(
            ("H", "f", "A", "bupper", "blower", "sense"), self._arrays[:6], strict=True
        ):
            setattr(problem, name, arr.ctypes.data)
        self._problem = problem
        self._result = _Result(x=x.ctypes.data, lam=self._lam.ctypes.data)
        fn = lib.daqp_quadprog
        fn.restype = None
        fn.argtypes = [ctypes.c_void_p] * 3
        self.x = x
        self.solve = functools.partial(
            fn,
            ctypes.addressof(self._result),
            ctypes.addressof(self._problem),
            ctypes.addressof(self._settings),
        )

    @property
    def exitflag(self) -> int:
        return self._result.exitflag

    @property
    def iterations(self) -> int:
        return self._result.iter


@functools.cache
def direct_library() -> ctypes.CDLL | None:
    if os.environ.get("HOCBF_DAQP_DIRECT", "1") == "0":
        return None
    try:
        import daqp

        if importlib.metadata.version("daqp") not in CHECKED_VERSIONS:
            return None
        lib = ctypes.CDLL(daqp.__file__)
    except (ImportError, OSError, importlib.metadata.PackageNotFoundError):
        return None
    return lib if _probe(lib, daqp) else None


def _probe(lib: ctypes.CDLL, daqp) -> bool:
    """One feasible and one infeasible QP give daqp.solve's flags, point and multipliers."""
    H = np.array([[2.0, 0.5], [0.5, 1.0]])
    f = np.array([0.3, -0.2])
    A = np.array([[1.0, 2.0]])
    bupper = np.array([1.0, 1.0, np.inf])
    sense = np.zeros(3, dtype=np.intc)
    for c in (0.5, 10.0):
        blower = np.array([-1.0, -1.0, c])
        solver = DirectDaqp(lib, H, f, A, bupper, blower, sense, np.zeros(2))
        solver.solve()
        x, _, flag, info = daqp.solve(H, f, A, bupper, blower, sense)
        if solver.exitflag != flag:
            return False
        if flag > 0 and not (np.allclose(solver.x, x, atol=1e-12)
                             and np.allclose(solver.lam, info["lam"], atol=1e-12)):  # fmt: skip
            return False
    return True


def direct_solver(H, f, A, bupper, blower, sense, x, lam=None) -> DirectDaqp | None:
    """A :class:`DirectDaqp` on these arrays, or None when the direct call is not safe."""
    lib = direct_library()
    return None if lib is None else DirectDaqp(lib, H, f, A, bupper, blower, sense, x, lam)
