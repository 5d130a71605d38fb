"""The step as an MX Function for the C compiler (FilterStep.native, docs/performance.md).

The SX step's C copies every output of every called part into a local of one function,
one scalar at a time: gcc was superlinear in the number of barriers on it (QP 20 with
256 discs: 11,600 lines, 12-22 s of gcc). Here the parts are called from MX, their outputs
copied as blocks (runs of consecutive entries, one loop each), and what is computed
outside them (the cost, the finite flag, masks) is one small SX Function of the step's
inputs and the parts' outputs: the same operations as the SX step, so the same values.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

STEP_OPTIONS = {"cse": True}


def native_step(
    name: str, inputs: list[ca.SX], outputs: list[ca.SX], calls: list[Any],
    input_names: tuple[str, ...], output_names: tuple[str, ...],
) -> Any:  # fmt: skip
    """The step (``inputs`` -> ``outputs``, SX in the placeholders of ``calls``: each
    (Function, its SX arguments, placeholders of its outputs)) as an MX Function that
    makes the calls and copies their outputs; None without calls or for sparse data."""
    if not calls or not all(e.sparsity().is_dense() for e in outputs):
        return None
    held = [ph for _, _, phs in calls for ph in phs]
    mx = [ca.MX.sym(n, v.sparsity()) for n, v in zip(input_names, inputs, strict=True)]
    results = []
    for k, (fn, args, _) in enumerate(calls):
        if not all(a.sparsity().is_dense() for a in args):
            return None
        results += fn.call(as_mx(f"{name}_args{k}", inputs, mx, args))
    values = as_mx(f"{name}_core", [*inputs, *held], [*mx, *results], outputs)
    return ca.Function(name, mx, values, list(input_names), list(output_names))


def as_mx(name: str, sources: list[ca.SX], mx: list[Any], exprs: list[ca.SX]) -> list[Any]:
    """Dense ``exprs`` in the symbols ``sources`` as MX in ``mx`` (the sources' MX
    counterparts): entries that are one of those symbols are copied from them (runs of
    consecutive entries of one source as one slice), the others computed by one SX
    Function of the sources (the same operations)."""
    where = {s.nz[k].element_hash(): (i, k) for i, s in enumerate(sources)
             for k in range(s.nnz())}  # fmt: skip
    computed: list[ca.SX] = []
    plans = []
    for e in exprs:
        plan = []
        for k in range(e.nnz()):
            v = e.nz[k]
            hit = where.get(v.element_hash()) if v.is_symbolic() else None
            if hit is None:
                hit = (-1, len(computed))
                computed.append(v)
            if plan and plan[-1][0] == hit[0] and plan[-1][2] == hit[1]:
                plan[-1][2] += 1  # the run goes on
            else:
                plan.append([hit[0], hit[1], hit[1] + 1])
        plans.append(plan)
    nz = [ca.reshape(m.nz[:], m.nnz(), 1) if m.nnz() else None for m in mx]
    if computed:
        rest = ca.Function(name, sources, [ca.vertcat(*computed)], STEP_OPTIONS)
        nz.append(rest.call(mx)[0])
    out = []
    for e, plan in zip(exprs, plans, strict=True):
        pieces = [nz[i][start:stop] for i, start, stop in plan]
        out.append(ca.reshape(ca.vertcat(*pieces), e.shape) if pieces else ca.MX(e.sparsity()))
    return out
