"""A CasADi Function evaluated through fixed NumPy buffers, optionally compiled to C.

Calling a CasADi Function with NumPy arguments costs 15-20 us of conversion per call;
``Function.buffer()`` evaluates on memory we own for well under a microsecond plus the
Function's own cost, which the C compiler cuts by 5-15x against CasADi's virtual machine.

Compiled code is cached on disk (``$HOCBF_CACHE_DIR``, else ``$XDG_CACHE_HOME/hocbf``,
else ``~/.cache/hocbf``), keyed by the SHA-256 of the generated C source, the compiler and
its flags, so a study that builds the same filter thousands of times compiles it once.
Every compiled Function is checked against the virtual machine before use (at a random
point, or at one the caller knows to be meaningful: :func:`compile_native`); a mismatch or
a failed compile falls back to the virtual machine with a warning (``compile="auto"``) or
raises :class:`CompileError` (``compile="jit"``).

Generated code that calls DAQP (a ``conic`` node with the "daqp" plugin, as in the
compiled rollout's step) is built against the DAQP of the CasADi wheel: its headers
(``<casadi>/include``) and ``libdaqp`` (linked with an rpath). Those flags are part of
the cache key.

Where libraries are cached, and when the cache is trusted: :mod:`hocbf.core.compile_cache`.
"""

from __future__ import annotations

import enum
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from hocbf.core.c_source import inline_min_max
from hocbf.core.cache_file import (
    DamagedLibraryError,
    OpenLibrary,
    UntrustedLibraryError,
    open_library,
    seal,
)
from hocbf.core.compile_cache import (
    cache_dir,
    private_dir,
    trusted_folder,
    unsafe_reason,
    warn_once,
)
from hocbf.core.options import parse_option
from hocbf.errors import CompileError

# No fused multiply-add contraction: the C code then repeats the VM's arithmetic exactly
# (gcc contracts by default where the target has FMA, e.g. on arm64). No semantic
# interposition: the generated helpers (fabs, fmin, copy, ...) are inlined instead of
# called through the PLT (15% of the rollout's step; the arithmetic is unchanged).
FLAGS = ("-O2", "-ffp-contract=off", "-fno-semantic-interposition", "-fPIC", "-shared")
# Symbol name inside every cached library; each library is loaded on its own, so one name
# serves all (CasADi resolves it per library).
SYMBOL = "hocbf_fn"
# Part of every library's name: libraries of an older layout (no trailer) are not looked up.
CACHE_FORMAT = "sealed-1"
# What CasADi's code generator writes for a conic node solved by DAQP.
DAQP_INCLUDE = "#include <daqp/api.h>"


__all__ = [
    "FLAGS",
    "cache_dir",
    "unsafe_reason",
    "SYMBOL",
    "CompileError",
    "CompileMode",
    "CompiledFunction",
    "NativeCode",
    "check_extra",
    "compile_native",
]


@dataclass(frozen=True)
class NativeCode:
    """A compiled Function: ``function`` (its external), the ``library`` file it is in
    (the cache entry, for messages) and ``load_path``, the name of the checked inode that
    was loaded: load entry points with ctypes from ``load_path``, never from ``library``
    (its path may have been swapped since the check, :mod:`hocbf.core.cache_file`)."""

    function: ca.Function
    library: Path
    load_path: Path


class CompileMode(enum.Enum):
    """How a :class:`CompiledFunction` evaluates: C when possible, C or error, or the VM."""

    AUTO = "auto"  # C if a compiler is found and the compiled code checks out, else the VM
    JIT = "jit"  # C, or CompileError
    VM = "vm"  # CasADi's virtual machine (no compiler needed)

    @classmethod
    def parse(cls, value: CompileMode | str) -> CompileMode:
        return parse_option(cls, value, "compile")


class CompiledFunction:
    """Evaluate a dense CasADi Function on preallocated float64 buffers.

    Write the arguments into ``inputs[i]`` (shape ``(function.nnz_in(i),)``, column-major
    for matrix arguments), call :meth:`evaluate`, read ``outputs[j]``. Nothing is
    allocated per call; the buffers are reused, so copy what must outlive the next call.

    Args:
        function: the CasADi Function (every input and output dense).
        compile: ``"auto"`` (default), ``"jit"`` or ``"vm"``, see :class:`CompileMode`.
        inputs, outputs: optional arrays to use as buffers (None entries are allocated),
            so that one Function can write straight into another consumer's memory. Each
            must be a C-contiguous float64 array with ``nnz`` entries.
        driver, extra: C code and Functions compiled into the same library
            (:func:`compile_native`); load their entry points from ``native.load_path``.

    Attributes:
        compiled: True when the C code is in use.
        native: its :class:`NativeCode` when compiled, else None.
    """

    def __init__(
        self,
        function: ca.Function,
        compile: CompileMode | str = "auto",
        inputs: Sequence[np.ndarray | None] = (),
        outputs: Sequence[np.ndarray | None] = (),
        driver: str = "",
        extra: Sequence[ca.Function] = (),
    ) -> None:
        mode = CompileMode.parse(compile)
        for i in range(function.n_in()):
            if not function.sparsity_in(i).is_dense():
                raise ValueError(f"{function.name()}: input {i} must be dense")
        for j in range(function.n_out()):
            if not function.sparsity_out(j).is_dense():
                raise ValueError(f"{function.name()}: output {j} must be dense")
        self.function = function
        self.inputs = _buffers(inputs, [function.nnz_in(i) for i in range(function.n_in())])
        self.outputs = _buffers(outputs, [function.nnz_out(j) for j in range(function.n_out())])
        self.compiled = False
        self.native: NativeCode | None = None
        impl = function
        if mode is not CompileMode.VM:
            native = compile_native(function, mode, driver=driver, extra=extra)
            if native is not None:
                impl, self.compiled, self.native = native.function, True, native
        self._impl = impl  # the buffer refers to it: keep it alive
        self._buffer, self.evaluate = impl.buffer()
        for i, arr in enumerate(self.inputs):
            self._buffer.set_arg(i, memoryview(arr.reshape(-1)))
        for j, arr in enumerate(self.outputs):
            self._buffer.set_res(j, memoryview(arr.reshape(-1)))

    def __repr__(self) -> str:
        how = "C" if self.compiled else "VM"
        return f"CompiledFunction({self.function.name()!r}, {how})"


class BufferedMap:
    """``function.map(n)`` on NumPy row blocks, evaluated in the VM through buffers.

    Calling a mapped Function with NumPy arrays converts them to CasADi matrices, which
    costs more than evaluating it (the arm's end-effector map at 4,500 points: 2.5 ms
    against 0.85 ms on buffers). Thread-safe (one lock: the buffers are shared).

    Args:
        function: a Function of dense column-vector inputs and outputs.
        n: the number of points.

    Call with one (n, nnz_in(i)) array per input (a C-ordered (n, k) block is the
    column-major (k, n) matrix the map takes); returns one (n, nnz_out(j)) copy per output.
    """

    def __init__(self, function: ca.Function, n: int) -> None:
        self.n = int(n)
        self._call = CompiledFunction(function.map(self.n), "vm")
        self._lock = threading.Lock()

    def __call__(self, *blocks: np.ndarray) -> list[np.ndarray]:
        with self._lock:
            for buffer, block in zip(self._call.inputs, blocks, strict=True):
                buffer[:] = np.broadcast_to(block, (self.n, buffer.size // self.n)).reshape(-1)
            self._call.evaluate()
            return [out.reshape(self.n, -1).copy() for out in self._call.outputs]


def _buffers(given: Sequence[np.ndarray | None], sizes: list[int]) -> tuple[np.ndarray, ...]:
    if len(given) > len(sizes):
        raise ValueError(f"{len(given)} buffers given for {len(sizes)} slots")
    out = []
    for k, size in enumerate(sizes):
        arr = given[k] if k < len(given) else None
        if arr is None:
            arr = np.zeros(size)
        elif arr.dtype != np.float64 or arr.size != size or not arr.flags.c_contiguous:
            raise ValueError(
                f"buffer {k} must be a C-contiguous float64 array of {size} entries, got "
                f"dtype {arr.dtype}, size {arr.size}"
            )
        out.append(arr)
    return tuple(out)


def find_compiler() -> str | None:
    """Path of the C compiler to use: ``$CC``, else cc, gcc or clang on PATH; None if none."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name:
            path = shutil.which(name)
            if path:
                return path
    return None


def compile_native(
    function: ca.Function,
    mode: CompileMode | str,
    *,
    check_at: Sequence[np.ndarray] | None = None,
    failure_expected: Callable[[list[np.ndarray]], bool] | None = None,
    copy: int = 0,
    driver: str = "",
    extra: Sequence[ca.Function] = (),
) -> NativeCode | None:
    """``function`` compiled to C (cached) and checked against the VM, loaded as an external.

    Args:
        function: a dense CasADi Function.
        mode: ``"auto"`` returns None (with a warning) when no compiler works or the check
            fails; ``"jit"`` raises :class:`CompileError` then.
        check_at: the inputs (one array per input) at which the compiled code must agree
            with the VM (default: a seeded random point). Give a meaningful point where a
            random one may make the code fail on purpose (a DAQP node aborts the C call
            where DAQP reports failure).
        failure_expected: given the VM's outputs at ``check_at``, True when the compiled
            call is expected to fail there (e.g. the VM's own verdict says DAQP failed);
            then a failing call passes the check (it failed exactly where the VM says it
            must) and nothing else is compared. Without it a failing call is a mismatch.
        copy: > 0 builds a separate library file (the same code): each file, loaded on
            its own, has its own static memory, so copies may run concurrently.
        driver: C source appended to the generated code (part of the cache key), e.g. a
            loop calling the Function as ``hocbf_fn(arg, res, iw, w, 0)`` (its work sizes
            from ``hocbf_fn_work``); load its entry points from ``load_path`` with ctypes.
        extra: more Functions generated into the same library under their own names
            (for the driver to call; part of the cache key, not checked here).

    Returns:
        The :class:`NativeCode`, or None (``"auto"`` only).
    """
    mode = CompileMode.parse(mode)
    compiler = find_compiler()
    try:
        if compiler is None:
            raise CompileError("no C compiler found (set $CC or install gcc)")
        native = _load_or_build(function, compiler, copy, driver, tuple(extra))
        key = _checked_key(function, native.load_path) if check_at is None else None
        if key is None or _CHECKED.get(key) is not function:
            _check_against_vm(function, native.function, check_at, failure_expected)
            if key is not None:
                if len(_CHECKED) >= _CHECKED_SIZE:
                    _CHECKED.pop(next(iter(_CHECKED)))
                _CHECKED[key] = function
    except (CompileError, OSError, RuntimeError, subprocess.SubprocessError) as err:
        if mode is CompileMode.JIT:
            raise CompileError(f"cannot compile {function.name()}: {err}") from err
        warnings.warn(
            f"{function.name()}: evaluating in CasADi's virtual machine ({err})",
            RuntimeWarning,
            stacklevel=3,
        )
        return None
    return native


# Libraries that passed the default check in this process, by (Function, file as it
# was): filters sharing one step Function (SafetyFilter.with_bounds, one per study
# rollout) load the same library again, and the check (two evaluations through CasADi
# matrices) cost about as much as the load. The file's inode, size and mtime are in the
# key, so a library changed on disk since is checked afresh; the Function is held so that
# its id stays its own.
_CHECKED: dict[tuple, ca.Function] = {}
_CHECKED_SIZE = 64


def _checked_key(function: ca.Function, library: Path) -> tuple | None:
    try:
        st = os.stat(library)
    except OSError:
        return None
    return (id(function), str(library), st.st_ino, st.st_size, st.st_mtime_ns)


def extra_flags(source: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(compile, link) flags that ``source`` needs beyond :data:`FLAGS`: the DAQP of the
    CasADi wheel when the generated code calls DAQP, else none.

    Raises:
        CompileError: the code calls DAQP but the wheel has no DAQP headers.
    """
    if DAQP_INCLUDE not in source:
        return (), ()
    root = Path(ca.__file__).parent
    if not (root / "include" / "daqp" / "api.h").exists():
        raise CompileError(f"the generated code calls DAQP, but {root / 'include'} has no DAQP")
    return (f"-I{root / 'include'}",), (f"-L{root}", "-ldaqp", f"-Wl,-rpath,{root}")


def library_path(
    function: ca.Function,
    compiler: str,
    copy: int = 0,
    driver: str = "",
    extra: tuple[ca.Function, ...] = (),
) -> tuple[Path, str]:
    """(path under :func:`cache_dir`, C source) of ``function``'s compiled library.

    The name holds the SHA-256 of the source, the compiler and every flag (with
    :func:`extra_flags`), and ``copy`` when > 0 (see :func:`compile_native`). Both are
    remembered per Function (see ``_SOURCES``)."""
    key = (id(function), compiler, copy, driver, tuple(map(id, extra)))
    hit = _SOURCES.get(key)
    # same length: the ids of extra are in the key
    stale = hit is None or hit[0] is not function
    if stale or any(a is not b for a, b in zip(hit[1], extra, strict=True)):
        symbols = function.sx_in() if function.is_a("SXFunction") else function.mx_in()
        renamed = ca.Function(SYMBOL, symbols, function.call(symbols))
        generator = ca.CodeGenerator(f"{SYMBOL}.c", {"with_header": False})
        generator.add(renamed)
        for fn in extra:
            generator.add(fn)
        source = inline_min_max(generator.dump()) + driver
        cflags, lflags = extra_flags(source)
        parts = (CACHE_FORMAT, source, compiler, *FLAGS, *cflags, *lflags)
        digest = hashlib.sha256("\0".join(parts).encode())
        suffix = f"_copy{copy}" if copy else ""
        if len(_SOURCES) >= _SOURCES_SIZE:
            _SOURCES.pop(next(iter(_SOURCES)))
        name = f"{SYMBOL}_{digest.hexdigest()[:32]}{suffix}.so"
        hit = _SOURCES[key] = (function, extra, name, source)
    return cache_dir() / hit[2], hit[3]


# (Function, compiler, copy, driver, extras) -> (the Function, the extras, library file
# name, C source), per process: code generation and hashing cost about 5 ms for the arm's
# QP (55), paid again by every filter that shares one step Function
# (SafetyFilter.with_bounds, one per study rollout). The objects are held so that their
# ids stay theirs; every load still checks the file and compares with the VM.
_SOURCES: dict[tuple, tuple[ca.Function, tuple[ca.Function, ...], str, str]] = {}
_SOURCES_SIZE = 32


def _load_or_build(
    function: ca.Function, compiler: str, copy: int, driver: str, extra: tuple[ca.Function, ...]
) -> NativeCode:
    """The library opened once, checked on its descriptor and loaded from it
    (:mod:`hocbf.core.cache_file`); built (again) when missing or damaged."""
    cached, source = library_path(function, compiler, copy, driver, extra)
    library = trusted_folder() / cached.name
    try:
        opened = open_library(library)
    except UntrustedLibraryError as err:
        warn_once(
            str(library),
            f"not loading the cached library: {err}; building a fresh one in a "
            f"private folder for this process",
        )
        library = private_dir() / cached.name
        opened = _open_or_none(library)
    except DamagedLibraryError as err:
        warn_once(str(library), f"rebuilding the cached library: {err}")
        opened = None
    if opened is None:
        _build(source, compiler, library)
        opened = open_library(library)
        if opened is None:
            raise CompileError(f"{library} vanished right after it was built")
    return NativeCode(ca.external(SYMBOL, str(opened.load_path)), library, opened.load_path)


def _open_or_none(library: Path) -> OpenLibrary | None:
    """A library of this process's private folder, None if missing or damaged."""
    try:
        return open_library(library)
    except DamagedLibraryError:
        return None


def _build(source: str, compiler: str, library: Path) -> None:
    """Compile ``source`` into ``library`` (its folder is private to this user)."""
    # Build in a private folder and rename into place: concurrent builders never see
    # a half-written library, and the last rename wins with identical content.
    with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
        c_file = Path(tmp) / f"{SYMBOL}.c"
        c_file.write_text(source)
        out = Path(tmp) / library.name
        cflags, lflags = extra_flags(source)
        run = subprocess.run(
            [compiler, *FLAGS, *cflags, str(c_file), "-o", str(out), *lflags, "-lm"],
            capture_output=True,
            text=True,
            timeout=600,
        )
        if run.returncode != 0:
            raise CompileError(f"{compiler} failed: {run.stderr.strip()[:500]}")
        # the trailer lets a load tell a whole library from a truncated one
        out.write_bytes(seal(out.read_bytes()))
        # whatever the umask, no one else may write it (else the next load refuses it)
        os.chmod(out, 0o700)
        os.replace(out, library)


def _check_against_vm(
    function: ca.Function,
    native: ca.Function,
    check_at: Sequence[np.ndarray] | None = None,
    failure_expected: Callable[[list[np.ndarray]], bool] | None = None,
) -> None:
    """Both evaluations agree (see :func:`compile_native`), or CompileError (stale or
    foreign code)."""
    if check_at is None:
        rng = np.random.default_rng(12345)
        check_at = [rng.standard_normal(function.nnz_in(i)) for i in range(function.n_in())]
    args = [ca.DM(np.asarray(v, dtype=float).reshape(-1)) for v in check_at]
    want = [np.asarray(v, dtype=float).ravel() for v in function.call(args)]
    try:
        got = [np.asarray(v, dtype=float).ravel() for v in native.call(args)]
    except RuntimeError as err:
        if failure_expected is not None and failure_expected(want):
            return
        raise CompileError(f"compiled code failed where the VM did not: {err}") from err
    if len(want) != len(got):
        raise CompileError("compiled code has a different number of outputs")
    for j, (w, g) in enumerate(zip(want, got, strict=True)):
        if w.shape != g.shape or not np.allclose(g, w, rtol=1e-9, atol=1e-12, equal_nan=True):
            raise CompileError(f"compiled output {j} differs from the virtual machine")


def check_extra(native: NativeCode, function: ca.Function) -> None:
    """One of ``extra`` Functions compiled into ``native``'s library (under its own name)
    agrees with the VM at a seeded random point, or :class:`CompileError`."""
    loaded = ca.external(function.name(), str(native.load_path))
    _check_against_vm(function, loaded)
