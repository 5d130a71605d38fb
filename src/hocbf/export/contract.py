"""The step-Function contract of docs/architecture.md, checked before anything is written.

Inputs (dense columns): t (1), x (n), u_nom (q), lower (q), upper (q), lower_rate (q),
upper_rate (q), p (n_p), s (n_s).  Outputs: H (nz, nz), f (nz), At (nz, k),
blower (nz + k), bupper (nz + k), mode (1), u_pass (q), flags (2), diag (d).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import casadi as ca

from hocbf.errors import DimensionError, HocbfError

INPUTS = ("t", "x", "u_nom", "lower", "upper", "lower_rate", "upper_rate", "p", "s")
OUTPUTS = ("H", "f", "At", "blower", "bupper", "mode", "u_pass", "flags", "diag")


class ExportError(HocbfError, ValueError):
    """A filter or its metadata cannot be exported as given (the message says why)."""


@dataclass(frozen=True)
class StepShape:
    """Sizes read from a step Function that satisfies the contract."""

    n: int
    q: int
    n_p: int
    n_s: int
    nz: int
    k: int
    d: int


def check_step(
    step: ca.Function, n_states: int, n_controls: int, n_params: int, n_settings: int
) -> StepShape:
    """The sizes of ``step``, or DimensionError/ExportError naming the first mismatch."""
    if not isinstance(step, ca.Function):
        raise ExportError(f"step_function must be a casadi.Function, got {type(step).__name__}")
    if step.n_in() != len(INPUTS) or step.n_out() != len(OUTPUTS):
        raise ExportError(
            f"step_function must map {len(INPUTS)} inputs {INPUTS} to {len(OUTPUTS)} outputs "
            f"{OUTPUTS}; got {step.n_in()} inputs and {step.n_out()} outputs"
        )
    q = n_controls
    expected_in = (1, n_states, q, q, q, q, q, n_params, n_settings)
    for i, (name, size) in enumerate(zip(INPUTS, expected_in, strict=True)):
        sp = step.sparsity_in(i)
        if (sp.size2() != 1 and sp.numel() > 0) or sp.numel() != size:
            raise DimensionError(
                f"step input {i} ({name}) must be a column of {size}, got {sp.size1()}x{sp.size2()}"
            )
        if not sp.is_dense():
            raise ExportError(f"step input {i} ({name}) must be dense")
    nz = step.size1_out(0)
    if step.size_out(0) != (nz, nz) or nz < q:
        raise DimensionError(f"H must be (nz, nz) with nz >= q = {q}, got {step.size_out(0)}")
    k = step.size2_out(2)
    d = step.numel_out(8)
    expected_out = {
        1: (nz, 1),
        2: (nz, k),
        3: (nz + k, 1),
        4: (nz + k, 1),
        5: (1, 1),
        6: (q, 1),
        7: (2, 1),
    }
    for i, shape in expected_out.items():
        got = step.size_out(i)
        if got != shape and not (shape[1] == 1 and got == (1, shape[0])):
            raise DimensionError(f"step output {i} ({OUTPUTS[i]}) must be {shape}, got {got}")
    return StepShape(n_states, q, n_params, n_settings, nz, k, d)


def diag_layout(
    diag_names: Mapping[str, slice | int | tuple[int, int]] | Sequence[str] | None, d: int
) -> list[tuple[str, int, int]]:
    """(name, start, stop) per diagnostic, from a mapping name -> slice/index/(start, stop)
    or one name per entry; checked to lie inside the d entries."""
    if diag_names is None:
        return [(f"diag{i}", i, i + 1) for i in range(d)]
    if isinstance(diag_names, Mapping):
        items = []
        for name, where in diag_names.items():
            if isinstance(where, slice):
                start, stop, _ = where.indices(d)
            elif isinstance(where, int):
                start, stop = where, where + 1
            else:
                start, stop = (int(v) for v in where)
            items.append((str(name), start, stop))
    else:
        names = [str(v) for v in diag_names]
        if len(names) != d:
            raise DimensionError(f"diag_names has {len(names)} names for {d} diag entries")
        items = [(name, i, i + 1) for i, name in enumerate(names)]
    for name, start, stop in items:
        if not 0 <= start < stop <= d:
            raise DimensionError(f"diagnostic {name!r} spans [{start}, {stop}) outside 0..{d}")
        if not name.isidentifier():
            raise ExportError(f"diagnostic name {name!r} must be an identifier (a C macro suffix)")
    return items
