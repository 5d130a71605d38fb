"""Assembling a filter's per-step QP from terms into one CasADi Function (docs/architecture.md).

A filter states its terms once, in CasADi: cost, HOCBF rows, feasibility rows, extra
decision variables, activation masks and diagnostics. :class:`QPBuilder` collects them in
the step's input symbols (:class:`StepInputs`) and :meth:`QPBuilder.build` turns them into
a :class:`FilterStep`: the step Function every driver runs (numeric step, compiled rollout,
C export) and the layouts to read its outputs.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.barrier import HOCBF
from hocbf.core.system import function_name
from hocbf.errors import DimensionError
from hocbf.filters.diagnostics import Diagnostics
from hocbf.filters.native_step import native_step
from hocbf.filters.outline import Lazy, call_parts
from hocbf.qp.measure import LOOP_ROWS, row_scale

STEP_INPUTS = ("t", "x", "u_nom", "lower", "upper", "lower_rate", "upper_rate", "p", "s")
STEP_OUTPUTS = ("H", "f", "At", "blower", "bupper", "mode", "u_pass", "flags", "diag")
# SX expansion repeats shared terms (Remark 2 candidates, Type-2 sub-filters): common
# subexpression elimination folds them, so the C code and the VM evaluate each once.
FUNCTION_OPTIONS = {"cse": True}


@dataclass(frozen=True)
class StepInputs:
    """The symbols of the step Function's inputs (n states, q inputs)."""

    t: ca.SX
    x: ca.SX
    u_nom: ca.SX
    lower: ca.SX
    upper: ca.SX
    lower_rate: ca.SX
    upper_rate: ca.SX

    @classmethod
    def make(cls, n: int, q: int) -> StepInputs:
        sym = ca.SX.sym
        return cls(
            sym("t"), sym("x", n), sym("u_nom", q), sym("u_min", q), sym("u_max", q),
            sym("u_min_dot", q), sym("u_max_dot", q),
        )  # fmt: skip

    @property
    def box(self) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        return self.lower, self.upper, self.lower_rate, self.upper_rate


@dataclass(frozen=True)
class ParamBlock:
    """Where a barrier's runtime parameters sit in the step's input ``p``."""

    name: str
    start: int
    size: int


@dataclass(frozen=True)
class Setting:
    """A live setting: one entry of the step's input ``s`` (e.g. k_F0 of a barrier)."""

    name: str
    index: int
    default: float
    owner: Any = field(default=None, compare=False)  # the filter whose attribute it is


@dataclass(frozen=True)
class FilterStep:
    """A filter's step Function and the layouts of its inputs and outputs.

    Attributes:
        function: (t, x, u_nom, lower, upper, lower_rate, upper_rate, p, s) ->
            (H, f, At, blower, bupper, mode, u_pass, flags, diag), see docs/architecture.md.
        post_function: (the same inputs, z (nz)) -> post diagnostics of a solution z.
        diagnostics, post_diagnostics: layouts of ``diag`` and of the post output.
        n, q, nz, k: states, inputs, decision variables (u and extra), rows.
        params: the parameter blocks of ``p`` in order; settings: the entries of ``s``.
        row_names: k labels.
        hessian: (nz, nz) the cost Hessian H, constant (the weight and the extra
            variables' weights are fixed at construction); the step also outputs it.
        parts: the Functions ``function`` calls (outlined per-barrier terms).
        native: None, or the same step as an MX Function for the C compiler: the parts'
            calls, then the rest of the step (SX) on their outputs. Its C copies the
            parts' outputs as blocks, where the SX step's C held every output of every
            part in a local of one function (gcc was superlinear in the barriers on it).
            The arithmetic is the SX step's, operation for operation.
        lazy_parts: the parts that are lazy terms (:meth:`QPBuilder.lazy`), called through
            a conditional: evaluated only where their flag is 1, in the VM and in C.
    """

    function: ca.Function
    post_function: ca.Function
    diagnostics: Diagnostics
    post_diagnostics: Diagnostics
    n: int
    q: int
    nz: int
    k: int
    params: tuple[ParamBlock, ...]
    settings: tuple[Setting, ...]
    row_names: tuple[str, ...]
    hessian: np.ndarray
    parts: tuple[ca.Function, ...] = ()
    native: ca.Function | None = None
    lazy_parts: tuple[ca.Function, ...] = ()

    @property
    def c_function(self) -> ca.Function:
        """The step a C compiler gets: ``native`` (block copies) from
        :data:`hocbf.qp.measure.LOOP_ROWS` rows, where the SX step's C grows with the rows,
        else the SX ``function`` (faster with few rows: the arm's 2,000-step rollout 2.7 ms
        against 3.4 ms with block copies). The same values either way."""
        if self.native is not None and self.k >= LOOP_ROWS:
            return self.native
        return self.function

    @property
    def n_params(self) -> int:
        return sum(b.size for b in self.params)

    @property
    def n_instructions(self) -> int:
        """SX instructions of the step, its outlined parts included (a call counts once)."""
        return self.function.n_instructions() + sum(f.n_instructions() for f in self.parts)

    @property
    def n_lazy_instructions(self) -> int:
        """Of :attr:`n_instructions`, those of the lazy terms (QPBuilder.lazy, e.g. Remark
        2's search): evaluated only at a step where their flag is 1."""
        return sum(f.n_instructions() for f in self.lazy_parts)


@dataclass
class _Row:
    a: ca.SX  # (1, q)
    c: ca.SX
    name: str
    w: dict[int, ca.SX]  # offset into w -> coefficient
    active: ca.SX | None
    unit: tuple[ca.SX, ca.SX, ca.SX] | None = None  # (a_full, c) at unit inf-norm, finite


def _unit_row(row: _Row, q: int, nw: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(a (1, q + nw), c, finite checks) of ``row`` divided by its scale (qp.verify's):
    the measure of violation is unchanged, and every driver hands DAQP well-scaled rows."""
    a_full = ca.horzcat(row.a, ca.SX.zeros(1, nw))
    for j, coef in row.w.items():
        a_full[0, q + j] = coef
    # one flag per row (1: every entry finite): the step's flag is the min over rows
    ok = ca.mmin(ca.vertcat(ca.vec(ca.fabs(a_full) < ca.inf), ca.fabs(row.c) < ca.inf))
    # the one row scale (a zero row keeps its units): idempotent, so a reader that divides
    # the written row by its scale again reads it unchanged
    scale = row_scale(a_full)
    return a_full / scale, row.c / scale, ok


@dataclass
class _PerBarrier:
    kind: str
    names: tuple[str, ...]
    masked: bool
    scalar_if_one: bool
    parts: list[tuple[ca.SX, ca.SX | None]] = field(default_factory=list)  # (expr, mask)


class QPBuilder:
    """Collects the terms of one step's QP over z = (u, w) in the symbols ``sym``.

    ``mask``: while set (by a combinator such as Type-2), added rows hold only where it is
    1 (else ``0 z >= -inf``) and masked per-barrier diagnostics read NaN / False / "".
    """

    def __init__(self, name: str, n: int, q: int, weight: np.ndarray) -> None:
        self.name, self.n, self.q = name, n, q
        self.sym = StepInputs.make(n, q)
        self.weight = weight
        self.mask: ca.SX | None = None
        self.mode: ca.SX = ca.SX(1.0)
        self.overlap: ca.SX = ca.SX(0.0)
        self.diag = Diagnostics()
        self._rows: list[_Row] = []
        self._w: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self._nw = 0
        self._params: dict[str, tuple[ParamBlock, ca.SX]] = {}
        self._settings: list[tuple[Setting, ca.SX]] = []
        self._per_barrier: dict[str, _PerBarrier] = {}
        self._post: list[tuple[str, str, Callable[[ca.SX], Any], bool]] = []
        self._must_be_finite: list[ca.SX] = []
        self._pending: list[tuple[str, list[tuple[Any, int, ca.SX]], list[Lazy]]] = []
        self._parts: list[ca.Function] = []
        self._calls: list[Any] = []  # (Function, arguments, placeholders of its outputs)
        self._outlining = False
        self._lazy: list[Lazy] = []
        self._n_lazy = 0  # the first _n_lazy of _parts are lazy terms

    # -- inputs --------------------------------------------------------------------------
    def params(self, name: str, size: int) -> ca.SX:
        """The (size,) block of ``p`` owned by barrier ``name`` (allocated on first use)."""
        if size == 0:
            return ca.SX(0, 1)
        hit = self._params.get(name)
        if hit is not None:
            if hit[0].size != size:
                raise DimensionError(
                    f"two barriers named {name!r} have {hit[0].size} and {size} parameters; "
                    "give parameterised barriers distinct names"
                )
            return hit[1]
        start = sum(b.size for b, _ in self._params.values())
        symbol = ca.SX.sym(f"p_{name}", size)
        self._params[name] = (ParamBlock(name, start, size), symbol)
        return symbol

    def barrier_args(self, barrier: HOCBF, owner: str | None = None) -> tuple[Any, ca.SX, ca.SX]:
        """(t, x, p) to call ``barrier``'s Functions with; ``owner`` names the barrier whose
        parameter block it shares (an energy barrier reads its position barrier's)."""
        p = self.params(owner or barrier.name, barrier.n_params)
        return self.sym.t, self.sym.x, p

    def setting(self, name: str, default: float, owner: Any = None) -> ca.SX:
        """A live setting's symbol (an entry of ``s``), ``default`` its initial value;
        ``owner`` is the filter whose attribute it is (a sub-filter inside a combinator)."""
        symbol = ca.SX.sym(name)
        entry = Setting(name, len(self._settings), float(default), owner)
        self._settings.append((entry, symbol))
        return symbol

    def require_finite(self, expr: Any) -> None:
        """A quantity the step decides with (a Type-2 activation edge): NaN or inf there
        makes the step FAILED, like non-finite QP data."""
        self._must_be_finite.append(ca.vec(ca.SX(expr)))

    def lazy(self, name: str, flag: Any, expr: Any, default: Any) -> ca.SX:
        """``expr`` where ``flag`` (0 or 1) is 1, else ``default`` (of expr's shape);
        inside :meth:`outlined` ``expr`` is evaluated only where ``flag`` is 1 (a
        conditional call, filters/outline.py), elsewhere it is one expression, every term
        evaluated. The values are the same either way."""
        # dense: a structural zero (an input a row does not read) is a 0 in the call
        expr, default = ca.densify(ca.SX(expr)), ca.densify(ca.SX(default))
        if default.shape != expr.shape:
            raise DimensionError(f"lazy {name!r}: default {default.shape}, expr {expr.shape}")
        lazy = Lazy(ca.SX.sym(name, expr.shape), ca.SX(flag), expr, default)
        if not self._outlining:
            return lazy.eager()
        self._lazy.append(lazy)
        return lazy.symbol

    # -- terms ---------------------------------------------------------------------------
    def add_variables(self, size: int, lower: Any, upper: Any, weight: Any, linear: Any) -> int:
        """Extra decision variables w (size,): bounds, Hessian diagonal, linear cost.
        Returns their offset in w (z = (u, w))."""
        offset = self._nw
        arrays = [np.broadcast_to(np.asarray(v, dtype=float), (size,)).copy()
                  for v in (lower, upper, weight, linear)]  # fmt: skip
        self._w.append((offset, *arrays))
        self._nw += size
        return offset

    def add_row(self, a: ca.SX, c: ca.SX, name: str, w: dict[int, Any] | None = None) -> None:
        """The row ``a @ u + sum_j w_coef_j w_j >= c`` (a (q,) or (1, q))."""
        a = ca.reshape(ca.SX(a), 1, self.q)
        coefs = {j: ca.SX(v) for j, v in (w or {}).items()}
        self._rows.append(_Row(a, ca.SX(c), name, coefs, self.mask))

    def per_barrier(
        self, key: str, expr: Any, kind: str = "float", names: tuple[str, ...] = (),
        masked: bool = True, scalar_if_one: bool = False,
    ) -> None:  # fmt: skip
        """Append one barrier's entries of diagnostic ``key`` (concatenated over barriers).

        ``scalar_if_one``: a filter with one barrier reports a plain scalar (else (N,)).
        """
        expr = ca.vec(ca.SX(expr))
        entry = self._per_barrier.setdefault(key, _PerBarrier(kind, names, masked, scalar_if_one))
        entry.parts.append((expr, self.mask if entry.masked else None))

    def post(self, name: str, kind: str, fn: Callable[[ca.SX], Any], scalar: bool = False) -> None:
        """A diagnostic of the solution: ``fn(z)`` with z the (nz,) SX decision vector."""
        self._post.append((name, kind, fn, scalar))

    @contextmanager
    def outlined(self, name: str) -> Iterator[None]:
        """The terms added inside (rows, per-barrier diagnostics, finite checks) become one
        Function of the step symbols they read, called from the step (a call node, not
        inlined): N barriers give N small functions, so the generated C grows and compiles
        linearly in N (one inlined function of N blocks made gcc superlinear). The values
        are those of the inlined terms, operation for operation. Nested uses are one.
        """
        if self._outlining:
            yield
            return
        n_rows, n_finite = len(self._rows), len(self._must_be_finite)
        n_parts = {key: len(e.parts) for key, e in self._per_barrier.items()}
        self._outlining, self._lazy = True, []
        try:
            yield
        finally:
            self._outlining = False
        rows = self._rows[n_rows:]
        for row in rows:
            row.unit = _unit_row(row, self.q, self._nw)
        slots: list[tuple[Any, Any, ca.SX]] = []  # (container, key, expr)
        for row in rows:
            slots += [(row, i, e) for i, e in enumerate(row.unit)]  # type: ignore[arg-type]
        for key, entry in self._per_barrier.items():
            parts = entry.parts
            slots += [(parts, i, parts[i][0]) for i in range(n_parts.get(key, 0), len(parts))]
        slots += [(self._must_be_finite, i, self._must_be_finite[i])
                  for i in range(n_finite, len(self._must_be_finite))]  # fmt: skip
        if slots:
            self._pending.append((function_name(self.name, name), slots, self._lazy))
        self._lazy = []

    def _call_parts(self) -> None:
        """Replace the outlined terms by the outputs of their called Functions. A part's
        rows leave it as one (1, rows * width) output of their a's and one (rows, 1) of
        their c's: the rows of a part (and of the parts mapped with it) are consecutive
        in At and the bounds, so the native step copies them as one block each."""
        sym = self.sym
        common = ca.vertcat(sym.t, sym.x, sym.u_nom, *sym.box)
        parts, layouts = [], []
        for name, slots, lazy in self._pending:
            rows = [box for box, i, _ in slots if isinstance(box, _Row) and i == 0]
            rest = [slot for slot in slots if not (isinstance(slot[0], _Row) and slot[1] < 2)]
            packed = [ca.horzcat(*(r.unit[0] for r in rows)),
                      ca.vertcat(*(r.unit[1] for r in rows))] if rows else []  # fmt: skip
            parts.append((name, [*packed, *(e for _, _, e in rest)], lazy))
            layouts.append((rows, rest))
        values, self._parts, self._calls, self._n_lazy = call_parts(common, parts)
        for (rows, rest), vals in zip(layouts, values, strict=True):
            if rows:
                width = vals[0].shape[1] // len(rows)
                for j, row in enumerate(rows):
                    a, c = vals[0][:, j * width : (j + 1) * width], vals[1][j]
                    row.unit = (a, c, row.unit[2])  # type: ignore[index]
                vals = vals[2:]
            for (box, i, _), value in zip(rest, vals, strict=True):
                if isinstance(box, _Row):
                    unit = list(box.unit)  # type: ignore[arg-type]
                    unit[i] = value
                    box.unit = (unit[0], unit[1], unit[2])
                elif box is self._must_be_finite:
                    box[i] = value
                else:
                    box[i] = (value, box[i][1])
        self._pending = []

    # -- the Function ---------------------------------------------------------------------
    def build(self) -> FilterStep:
        self._call_parts()
        sym, q = self.sym, self.q
        nz, k = q + self._nw, len(self._rows)
        H = ca.DM.zeros(nz, nz)
        H[:q, :q] = self.weight
        f = ca.SX.zeros(nz, 1)
        f[:q] = -ca.mtimes(ca.DM(self.weight), sym.u_nom)
        zlo, zhi = ca.SX(sym.lower), ca.SX(sym.upper)
        w_lo, w_hi = ca.DM.zeros(self._nw), ca.DM.zeros(self._nw)
        for offset, lo, hi, weight, linear in self._w:
            sl = slice(q + offset, q + offset + lo.size)
            for j in range(lo.size):
                H[q + offset + j, q + offset + j] = weight[j]
            f[sl] = ca.DM(linear)
            w_lo[offset : offset + lo.size] = lo
            w_hi[offset : offset + hi.size] = hi
        zlo, zhi = ca.vertcat(zlo, w_lo), ca.vertcat(zhi, w_hi)
        A = ca.SX.zeros(k, nz)
        c = ca.SX.zeros(k, 1)
        # the inputs too: a NaN state component the rows do not read is still an error
        finite = [ca.fabs(f) < ca.inf, ca.fabs(sym.x) < ca.inf, ca.fabs(sym.u_nom) < ca.inf]
        for i, row in enumerate(self._rows):
            a_unit, c_unit, ok = row.unit or _unit_row(row, q, self._nw)
            if a_unit.shape[1] < nz:  # variables added after the row: their coefficients are 0
                a_unit = ca.horzcat(a_unit, ca.SX.zeros(1, nz - a_unit.shape[1]))
            if row.active is None:
                A[i, :], c[i] = a_unit, c_unit
                finite.append(ok)
            else:
                A[i, :] = ca.if_else(row.active, a_unit, ca.SX.zeros(1, nz))
                c[i] = ca.if_else(row.active, c_unit, -ca.inf)
                finite.append(ca.if_else(row.active, ok, ca.DM.ones(ok.shape)))
        finite += [ca.fabs(e) < ca.inf for e in self._must_be_finite]
        all_finite = ca.mmin(ca.vertcat(*finite))
        u_pass = ca.fmin(ca.fmax(sym.u_nom, sym.lower), sym.upper)
        for key, entry in self._per_barrier.items():
            value = ca.vertcat(*(e if m is None else _masked(e, m, entry.kind)
                                 for e, m in entry.parts))  # fmt: skip
            scalar = entry.scalar_if_one and value.numel() == 1
            self.diag.add(key, value, entry.kind, entry.names, scalar=scalar)
        p_blocks = [b for b, _ in self._params.values()]
        p = ca.vertcat(*(s for _, s in self._params.values())) if p_blocks else ca.SX(0, 1)
        settings = [s for s, _ in self._settings]
        s = ca.vertcat(*(x for _, x in self._settings)) if settings else ca.SX(0, 1)
        inputs = [sym.t, sym.x, sym.u_nom, *sym.box, p, s]
        # densify: a row with structural zeros (a wall b = 1 - x_0 on a plane) would make
        # At sparse, and every driver reads dense buffers
        outputs = [
            ca.SX(H), f, ca.densify(A.T), ca.vertcat(zlo, c),
            ca.vertcat(zhi, ca.inf * ca.DM.ones(k)),
            self.mode, u_pass, ca.vertcat(self.overlap, all_finite), self.diag.vector(),
        ]  # fmt: skip
        native = native_step(
            function_name(self.name, "step"), inputs, outputs, self._calls, STEP_INPUTS,
            STEP_OUTPUTS,
        )  # fmt: skip
        held = [ph for _, _, phs in self._calls for ph in phs]
        called = [v for fn, args, _ in self._calls for v in fn.call(args, False, True)]
        function = ca.Function(
            function_name(self.name, "step"), inputs,
            ca.substitute(outputs, held, called) if held else outputs, list(STEP_INPUTS),
            list(STEP_OUTPUTS), FUNCTION_OPTIONS,
        )  # fmt: skip
        z = ca.SX.sym("z", nz)
        post = Diagnostics()
        for name, kind, fn, scalar in self._post:
            post.add(name, fn(z), kind, scalar=scalar)
        post_function = ca.Function(
            function_name(self.name, "post"), [*inputs, z], [post.vector()],
            [*STEP_INPUTS, "z"], ["post"], FUNCTION_OPTIONS,
        )  # fmt: skip
        return FilterStep(
            function, post_function, self.diag, post, self.n, q, nz, k, tuple(p_blocks),
            tuple(settings), tuple(r.name for r in self._rows), np.array(H, dtype=float),
            tuple(self._parts), native, tuple(self._parts[: self._n_lazy]),
        )  # fmt: skip


def _masked(expr: ca.SX, mask: ca.SX, kind: str) -> ca.SX:
    """A masked per-barrier diagnostic: its value where ``mask`` is 1, else NaN / False / -1."""
    fill = {"float": float("nan"), "bool": 0.0, "int": -1.0, "code": -1.0}[kind]
    return ca.if_else(mask, expr, fill * ca.DM.ones(expr.shape))
