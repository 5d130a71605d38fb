"""A filter built on the step-Function core, exported and timed: the glue behind
``flt.export_c(directory, name=...)`` and the bench's export row.

What a filter provides (docs/architecture.md):

* ``flt.step_function``: the step (its input sizes give n, q, n_p, n_s);
* ``flt.bounds``: the :class:`~hocbf.InputBounds`; constant bounds are baked in,
  time-varying ones start at their value at t = 0 and are set per step in C with
  ``<name>_set_bounds`` (a warning says so);
* ``flt.settings``: the live settings' values, a mapping name -> value(s) in the step's
  order or a flat array (optional when n_s = 0);
* ``flt.diagnostics``: name -> slice, or name -> (slice, kind) (optional);
* ``flt.post_function``: optional (z, diag) -> post.
"""

from __future__ import annotations

import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from hocbf.export.contract import ExportError
from hocbf.export.driver import build, time_export
from hocbf.export.writer import Export, export_c


def export_filter(
    flt: Any,
    directory: str | Path,
    name: str,
    daqp: str | Path | None = None,
    force: bool = False,
) -> Export:
    """Export ``flt`` (attributes in the module docstring) with :func:`export_c`."""
    step = getattr(flt, "step_function", None)
    if step is None:
        raise ExportError(f"{type(flt).__name__} has no step_function to export")
    n_s = step.numel_in(8)
    bounds = flt.bounds
    if bounds.is_time_varying:
        warnings.warn(
            f"{type(flt).__name__} has time-varying bounds: the export starts from their "
            "value at t = 0; call <name>_set_bounds before each step (driver: --bounds)",
            stacklevel=2,
        )
    lower, upper = bounds.at(0.0)
    lower_rate, upper_rate = bounds.rate(0.0)
    # many rows: the C of the block-copy form (FilterStep.c_function), the same values
    c_form = getattr(getattr(flt, "step", None), "c_function", None)
    return export_c(
        step if c_form is None else c_form,
        directory,
        name,
        n_states=step.numel_in(1),
        n_controls=step.numel_in(2),
        n_params=step.numel_in(7),
        n_settings=n_s,
        settings_values=_settings(getattr(flt, "settings", None), n_s),
        diag_names=_diag_names(getattr(flt, "diagnostics", None)),
        lower=lower,
        upper=upper,
        lower_rate=lower_rate,
        upper_rate=upper_rate,
        post_function=_post_of_solution(getattr(flt, "post_function", None), step),
        daqp=daqp,
        force=force,
    )


def _post_of_solution(post: Any, step: Any) -> Any:
    """The filter's post diagnostics as (z, diag) -> post, the C layer's form.

    A filter's ``post_function`` takes the step's inputs and z; the parts that read only z
    (slack, omega) are exported. One that needs the step's inputs too (the slack filter's
    violation of its plain rows) is left out of the export, with a warning.
    """
    if post is None or post.numel_out(0) == 0:
        return None
    inputs = post.sx_in()
    out = post.call(inputs)[0]
    z, others = inputs[-1], ca.vertcat(*[ca.vec(v) for v in inputs[:-1]])
    if ca.depends_on(out, others):
        warnings.warn(
            "this filter's post diagnostics read the step's inputs, not only its solution z: "
            "the export leaves them out (docs/export.md)",
            stacklevel=3,
        )
        return None
    diag = ca.SX.sym("diag", step.numel_out(8))
    return ca.Function(post.name() + "_z", [z, diag], [out])


def time_filter_export(
    flt: Any, rows: np.ndarray, repeat: int = 20, daqp: str | Path | None = None
) -> dict[str, float | int | None]:
    """Export ``flt`` to a temporary folder, build it, and time the exported step beside
    ``flt.solve`` on the same driver rows (N, 1 + n + q + n_p); the bench's export row.

    Returns :func:`hocbf.export.time_export`'s dictionary (ns; ``code_bytes``).
    """
    rows = np.asarray(rows, dtype=float)
    with tempfile.TemporaryDirectory() as tmp:
        export = export_filter(flt, tmp, "bench_filter", daqp=daqp)
        build(export, jobs=2)
        n, q, n_p = export.shape.n, export.shape.q, export.shape.n_p

        def python_step(row: np.ndarray) -> object:
            t, x, u_nom = row[0], row[1 : 1 + n], row[1 + n : 1 + n + q]
            if n_p:
                return flt.solve(t, x, u_nom, params=row[1 + n + q :])
            return flt.solve(t, x, u_nom)

        return time_export(export, rows, python_step, repeat=repeat)


def _settings(settings: Any, n_s: int) -> np.ndarray:
    if settings is None:
        if n_s:
            raise ExportError(f"the step takes {n_s} settings but the filter has no .settings")
        return np.zeros(0)
    if isinstance(settings, Mapping):
        parts = [np.atleast_1d(np.asarray(v, dtype=float)).reshape(-1) for v in settings.values()]
        values = np.concatenate(parts) if parts else np.zeros(0)
    else:
        values = np.asarray(settings, dtype=float).reshape(-1)
    if values.size != n_s:
        raise ExportError(f"the filter's settings hold {values.size} values, the step takes {n_s}")
    return values


def _diag_names(diagnostics: Any) -> dict[str, slice] | None:
    if diagnostics is None:
        return None
    names = {}
    for key, where in dict(diagnostics).items():
        names[str(key)] = where[0] if isinstance(where, tuple) else where
    return names
