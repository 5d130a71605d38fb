"""Per-barrier parts of a step, shared by barriers of one structure (docs/performance.md).

A step's terms for one barrier become one SX Function, called from the step (a call
node). Barriers of one kind (N discs with different centres) give Functions that differ
only in their constants: :func:`call_parts` lifts the constants that differ into an input
and maps the lifted Function over those barriers (the step symbols they share passed once,
each barrier's own symbols and constants per column). The generated C then holds one body
per structure, whatever N, and gcc compiles it once.

The lifted Function repeats the part's instructions one for one (the differing constants
read from an input instead of literals), so its values are bitwise those of the part; that
is checked at a random point (first and last member) before the lifted form is used.

A part may hold lazy terms (:class:`Lazy`, e.g. Remark 2's search): an expression needed
only where a flag is 1. SX has no branch that skips work, so a lazy term becomes a call
of a conditional (an MX Function around a CasADi ``Switch``) that evaluates the term's
own Function only where the flag is 1 and passes the default (computed in the part)
through elsewhere, in the VM and in the generated C alike. Lazy terms of one structure
share one lifted Function too; their differing constants are passed to the call as
literals, which the part's own lifting then reads from its input.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

_CONST, _INPUT, _OUTPUT, _CALL = ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CALL


@dataclass(frozen=True)
class Lazy:
    """``symbol`` stands for ``expr`` where ``flag`` is 1 and for ``default`` (an
    expression of the same shape) elsewhere; ``expr`` is evaluated only where ``flag``
    is 1 (``flag`` must be 0 or 1)."""

    symbol: ca.SX
    flag: ca.SX
    expr: ca.SX
    default: ca.SX

    def eager(self) -> ca.SX:
        """The same value as one SX expression (every term evaluated)."""
        return ca.if_else(self.flag, self.expr, self.default)


def _called(fn: ca.Function) -> dict[int, ca.Function]:
    """The Functions called by ``fn``'s call instructions, by instruction index."""
    calls = [k for k in range(fn.n_instructions()) if fn.instruction_id(k) == _CALL]
    if not calls:
        return {}
    nodes = fn.instructions_sx()
    return {k: nodes[k].which_function() for k in calls}


def _signature(fn: ca.Function) -> tuple[Any, ...]:
    """The instruction sequence of ``fn`` without the constants' values (a call names the
    Function it calls)."""
    called = _called(fn)
    ops = tuple(
        (fn.instruction_id(k), tuple(fn.instruction_input(k)), tuple(fn.instruction_output(k)),
         called[k].name() if k in called else None)
        for k in range(fn.n_instructions())
    )  # fmt: skip
    sparsity = tuple(fn.sparsity_out(i).serialize() for i in range(fn.n_out()))
    return (fn.nnz_in(0), sparsity, ops)


def _constants(fn: ca.Function) -> np.ndarray:
    """The constants of ``fn`` in instruction order."""
    values = [fn.instruction_constant(k) for k in range(fn.n_instructions())
              if fn.instruction_id(k) == _CONST]  # fmt: skip
    return np.array(values, dtype=float)


def _lifted(fn: ca.Function, vary: list[int], name: str) -> ca.Function:
    """(common, member, k) -> outputs of ``fn``(common, member), the constants numbered
    ``vary`` (in instruction order) read from k, the others kept as literals."""
    slot = {c: j for j, c in enumerate(vary)}
    inputs = [ca.SX.sym(f"i{i}", fn.nnz_in(i)) for i in range(fn.n_in())]
    kappa = ca.SX.sym("k", len(vary))
    work: dict[int, ca.SX] = {}
    outs = [[ca.SX(0)] * fn.nnz_out(i) for i in range(fn.n_out())]
    called = _called(fn)
    n_const = 0
    for k in range(fn.n_instructions()):
        op, arg, res = fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k)
        if op == _CALL:
            _replay_call(called[k], arg, res, work)
        elif op == _CONST:
            j = slot.get(n_const)
            work[res[0]] = ca.SX(fn.instruction_constant(k)) if j is None else kappa[j]
            n_const += 1
        elif op == _INPUT:
            work[res[0]] = inputs[arg[0]][arg[1]]
        elif op == _OUTPUT:
            outs[res[0]][res[1]] = work[arg[0]]
        elif len(arg) == 1:
            work[res[0]] = ca.SX.unary(op, work[arg[0]])
        elif len(arg) == 2:
            work[res[0]] = ca.SX.binary(op, work[arg[0]], work[arg[1]])
        else:
            raise NotImplementedError(f"instruction {op} with {len(arg)} arguments")
    values = [ca.SX(fn.sparsity_out(i), ca.vertcat(*o)) if o else ca.SX(fn.sparsity_out(i))
              for i, o in enumerate(outs)]  # fmt: skip
    return ca.Function(name, [*inputs, kappa], values)


def _replay_call(called: ca.Function, arg: list[int], res: list[int], work: dict) -> None:
    """A call instruction of the lifted Function: the same Function on the same values
    (``arg``/``res``: work indices of the call's input and output nonzeros, -1 unused)."""
    args, start = [], 0
    for i in range(called.n_in()):
        size = called.nnz_in(i)
        entries = [work[j] if j >= 0 else ca.SX(0) for j in arg[start : start + size]]
        args.append(ca.SX(called.sparsity_in(i), ca.vertcat(*entries)) if size else
                    ca.SX(called.sparsity_in(i)))  # fmt: skip
        start += size
    outs = called.call(args, False, True)
    values = [v.nz[j] for v in outs for j in range(v.nnz())]
    for j, value in zip(res, values, strict=True):
        if j >= 0:
            work[j] = value


def _same_values(fn: ca.Function, lifted: ca.Function, constants: np.ndarray) -> bool:
    rng = np.random.default_rng(0)
    point = [rng.uniform(-2.0, 2.0, fn.nnz_in(i)) for i in range(fn.n_in())]
    a, b = fn.call(point), lifted.call([*point, constants])
    return all(
        np.array_equal(np.asarray(u, dtype=float), np.asarray(v, dtype=float), equal_nan=True)
        for u, v in zip(a, b, strict=True)
    )


def _columns(value: ca.SX, n: int) -> list[ca.SX]:
    width = value.shape[1] // n
    return [value[:, i * width : (i + 1) * width] for i in range(n)]


_Member = tuple[int, ca.SX, "np.ndarray | None"]  # (item index, member symbols, constants)


def _groups(
    common: ca.SX, items: list[tuple[str, list[ca.SX], Any]]
) -> list[tuple[ca.Function, list[_Member]]]:
    """Items (name, expressions, key) as called Functions: items of one structure (same
    instructions and key) share one Function of (common, member, k) lifted from the first,
    k the constants that differ (per member); any other item gets its own Function of
    (common, member) (its constants None)."""
    shared = {common[i].element_hash() for i in range(common.numel())}
    groups: dict[tuple[Any, ...], list[tuple[int, ca.Function, ca.SX, np.ndarray]]] = {}
    for index, (name, exprs, key) in enumerate(items):
        own = [s for s in ca.symvar(ca.veccat(*exprs)) if s.element_hash() not in shared]
        member = ca.vertcat(*own) if own else ca.SX(0, 1)
        fn = ca.Function(name, [common, member], exprs, {"cse": True})
        groups.setdefault((key, _signature(fn)), []).append((index, fn, member, _constants(fn)))
    out: list[tuple[ca.Function, list[_Member]]] = []
    for members in groups.values():
        if len(members) > 1:
            table = np.stack([c for *_, c in members], axis=1)  # (constants, members)
            vary = [i for i in range(table.shape[0]) if not np.all(table[i] == table[i, :1])]
            first, last = members[0], members[-1]
            lifted = _lifted(first[1], vary, f"{first[1].name()}_shared")
            if all(_same_values(m[1], lifted, m[3][vary]) for m in (first, last)):
                out.append((lifted, [(m[0], m[2], m[3][vary]) for m in members]))
                continue
        out += [(fn, [(index, member, None)]) for index, fn, member, _ in members]
    return out


def _conditional(fn: ca.Function) -> ca.Function:
    """(flag, fn's inputs, default) -> fn's one output where flag is 1, else default; only
    the branch taken is evaluated (a Switch inside an MX Function, which SX calls as a
    node; its branches take the same inputs)."""
    ins = [ca.SX.sym(f"i{i}", fn.sparsity_in(i)) for i in range(fn.n_in())]
    default = ca.SX.sym("default", fn.sparsity_out(0))
    taken = ca.Function(f"{fn.name()}_taken", [*ins, default], fn.call(ins))
    kept = ca.Function(f"{fn.name()}_default", [*ins, default], [default])
    switch = ca.Function.if_else(f"{fn.name()}_switch", taken, kept)
    flag = ca.MX.sym("flag")
    args = [ca.MX.sym(f"i{i}", s.sparsity()) for i, s in enumerate([*ins, default])]
    return ca.Function(f"{fn.name()}_lazy", [flag, *args], switch.call([flag, *args]))


def _lazy_calls(
    common: ca.SX, parts: list[tuple[str, list[ca.SX], list[Lazy]]], functions: list
) -> list[list[ca.SX]]:
    """Every part's expressions with its lazy symbols replaced by conditional calls."""
    lazies = [(i, lazy) for i, (_, _, own) in enumerate(parts) for lazy in own]
    items = [(f"{parts[i][0]}_lazy{j}", [lazy.expr], None) for j, (i, lazy) in enumerate(lazies)]
    subs: list[tuple[list[ca.SX], list[ca.SX]]] = [([], []) for _ in parts]
    for fn, members in _groups(common, items):
        cond = _conditional(fn)
        for index, member, constants in members:
            part, lazy = lazies[index]
            args = [lazy.flag, common, member]
            args += [] if constants is None else [ca.SX(ca.DM(constants))]
            subs[part][0].append(lazy.symbol)
            subs[part][1].append(cond.call([*args, lazy.default], False, True)[0])
        functions.append(fn)
    return [ca.substitute(exprs, *sub) if sub[0] else exprs
            for (_, exprs, _), sub in zip(parts, subs, strict=True)]  # fmt: skip


Call = tuple[ca.Function, list[ca.SX], list[ca.SX]]  # (Function, arguments, placeholders)


def call_parts(
    common: ca.SX, parts: list[tuple[str, list[ca.SX], list[Lazy]]]
) -> tuple[list[list[ca.SX]], list[ca.Function], list[Call], int]:
    """Each part's expressions as outputs of a called Function: parts of one structure
    become one Function mapped over them (``common``: the step symbols every part may
    read, passed once; each part's other symbols and its differing constants, per part).
    A part's lazy terms (its third entry) become conditional calls inside it.

    Returns the values of every part's expressions, in placeholder symbols (one per
    output of a call), the Functions called (their instruction counts make up the
    step's), the calls, each (Function, its arguments, its outputs' placeholders), and
    how many of the Functions (the first) are lazy terms, evaluated only where flagged.
    """
    functions: list[ca.Function] = []
    exprs = _lazy_calls(common, parts, functions)
    n_lazy = len(functions)
    items = [(name, e, None) for (name, _, _), e in zip(parts, exprs, strict=True)]
    values: list[list[ca.SX]] = [[] for _ in parts]
    calls: list[Call] = []
    for fn, members in _groups(common, items):
        functions.append(fn)
        if members[0][2] is None:  # one of a kind, or not exactly liftable
            index, member, _ = members[0]
            calls.append((fn, [common, member], _placeholders(fn, len(calls))))
            values[index] = calls[-1][2]
            continue
        n = len(members)
        mapped = fn.map(f"{fn.name()}_map", "serial", n, [0], [])
        table = np.stack([c for *_, c in members], axis=1)
        args = [common, ca.horzcat(*(m[1] for m in members)), ca.SX(ca.DM(table))]
        calls.append((mapped, args, _placeholders(mapped, len(calls))))
        outs = [_columns(v, n) for v in calls[-1][2]]
        for j, (index, *_) in enumerate(members):
            values[index] = [out[j] for out in outs]
    return values, functions, calls, n_lazy


def _placeholders(fn: ca.Function, k: int) -> list[ca.SX]:
    return [ca.SX.sym(f"call{k}_{i}", fn.sparsity_out(i)) for i in range(fn.n_out())]
