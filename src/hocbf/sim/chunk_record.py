"""A compiled chunk's output rows read back into a rollout's statuses and info columns.

The rows hold what each compiled step computed (:mod:`hocbf.sim.compiled_step`'s
layout); this module turns them into what :func:`hocbf.simulate` records at the same
steps: the status (and ``qp_status``), the diagnostics, ``solver_reason``, ``residual``,
``fallback`` and ``worst_violation``, including the text ``hocbf.qp.solve.verify``
writes for a certified-infeasible step.
"""

from __future__ import annotations

import numpy as np

from hocbf.filters.driver import NOT_ACTIVE_REASON
from hocbf.qp import QPStatus
from hocbf.qp.backends import DAQP_INFEASIBLE, daqp_result
from hocbf.qp.solve import CERTIFIED_PREFIX, CERTIFIED_SUFFIX
from hocbf.sim.compiled_step import CompiledStep
from hocbf.sim.info_table import InfoTable
from hocbf.sim.step_graph import FALLBACK_CODE

COMPILED_REASON = "compiled daqp (CasADi conic): point and KKT conditions verified"

# The text hocbf.qp.solve.verify writes for a certified-infeasible DAQP answer.
_INFEASIBLE_PREFIX = f"{daqp_result(None, DAQP_INFEASIBLE, None).message}; {CERTIFIED_PREFIX}"


def record_rows(
    compiled: CompiledStep,
    info: InfoTable,
    status: np.ndarray,
    k: int,
    out: np.ndarray,
    code: np.ndarray,
) -> int:
    """Write steps k .. k + L - 1 (out (L, size), kept steps only, their verdicts code
    (L,)) into ``status`` (N,) and ``info``; returns how many of them are C fallbacks
    (certified infeasible)."""
    j = out.shape[0]
    stop = k + j
    layout, step = compiled.layout, compiled.step
    if step is None:
        status[k:stop] = QPStatus.NOT_ACTIVE
        return 0
    # decoded float entries are views of out, the others new arrays (the table's own)
    for key, values in step.diagnostics.decode_rows(layout.take("diag", out)).items():
        info.put_rows(key, k, values, fresh=values.base is None)
    for key, values in step.post_diagnostics.decode_rows(layout.take("post", out)).items():
        info.put_rows(key, k, values, fresh=values.base is None)
    use_qp, residual = layout.take("use_qp", out)[:, 0], layout.take("residual", out)[:, 0]
    overlap = layout.take("flags", out)[:, 0]
    # the kept steps are trusted (code 0) or C fallbacks: any nonzero code is a fallback
    if not code.any() and use_qp.min() > 0.5:
        # the usual chunk: every step a verified QP, one status and one reason for all
        # (fmax ignores NaN: a NaN flag is no overlap, as > 0.5 says below)
        info.fill_rows("qp_status", k, stop, QPStatus.OPTIMAL)
        if np.fmax.reduce(overlap) > 0.5:
            status[k:stop] = np.where(overlap > 0.5, QPStatus.OVERLAP, QPStatus.OPTIMAL)
        else:
            status[k:stop] = QPStatus.OPTIMAL
        info.fill_rows("solver_reason", k, stop, COMPILED_REASON)
        info.put_rows("residual", k, residual)
        info.fill_rows("fallback", k, stop, False)
        info.fill_rows("worst_violation", k, stop, 0.0)
        return 0
    use_qp = use_qp > 0.5
    fallback = code == FALLBACK_CODE
    n_fallback = int(np.count_nonzero(fallback))
    rows = np.where(use_qp, QPStatus.OPTIMAL, QPStatus.NOT_ACTIVE)
    rows[fallback] = QPStatus.INFEASIBLE
    info.put_rows("qp_status", k, rows)
    status[k:stop] = np.where(overlap > 0.5, QPStatus.OVERLAP, rows)
    reasons = np.where(use_qp, COMPILED_REASON, NOT_ACTIVE_REASON)
    residual = np.where(use_qp, residual, np.nan)
    worst = np.zeros(j)
    if n_fallback:  # what the Python path reports at these steps
        s_lv, worst[fallback] = layout.take("least_violation", out[fallback]).T
        texts = infeasible_reasons(s_lv)
        reasons = reasons.astype(np.result_type(reasons, texts))
        reasons[fallback] = texts
        residual[fallback] = np.nan
    info.put_rows("solver_reason", k, reasons, fresh=True)
    info.put_rows("residual", k, residual, fresh=True)
    info.put_rows("fallback", k, fallback, fresh=True)
    info.put_rows("worst_violation", k, worst, fresh=True)
    return n_fallback


def infeasible_reasons(s_lv: np.ndarray) -> np.ndarray:
    """(m,) str: the solver_reason of certified-infeasible steps with least violations
    s_lv (m,), formatted as qp.solve.verify formats one (``:.3e``), for a chunk at once."""
    text = np.char.mod("%.3e", np.asarray(s_lv, dtype=float))
    return np.char.add(np.char.add(_INFEASIBLE_PREFIX, text), CERTIFIED_SUFFIX)
