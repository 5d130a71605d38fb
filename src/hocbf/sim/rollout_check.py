"""The per-step info table of a compiled rollout, filled by chunks and by single steps.

The steps' verification is no longer done here: each compiled step computes its verdict
from the QP data (:mod:`hocbf.qp.measure`, read by :mod:`hocbf.sim.rollout`).
"""

from __future__ import annotations

import enum
from typing import Any

import numpy as np


class InfoTable:
    """Per-step diagnostics of N steps, filled by chunks and by single steps in time order.

    ``finish`` gives what :func:`hocbf.sim.simulate.stack_info` gives for the same
    per-step dicts: one array per key seen, absent steps filled with NaN, "" or False.
    """

    def __init__(self, n_steps: int) -> None:
        self.n = n_steps
        self._cols: dict[str, np.ndarray] = {}
        self._kind: dict[str, str] = {}

    def _column(self, key: str, sample: Any) -> np.ndarray:
        col = self._cols.get(key)
        if col is None:
            shape = np.shape(sample)
            if isinstance(sample, enum.Enum):
                kind, col = "object", np.full(self.n, None, dtype=object)
            elif isinstance(sample, str) or (
                isinstance(sample, np.ndarray) and sample.dtype.kind in "UO"
            ):
                # a NumPy str column, widened when a longer value comes: a chunk's block
                # is then one copy, with no Python str per row
                kind, col = "str", np.full((self.n, *shape), "", dtype="<U1")
            elif isinstance(sample, (bool, np.bool_)) or (
                isinstance(sample, np.ndarray) and sample.dtype == bool
            ):
                kind, col = "bool", np.zeros((self.n, *shape), dtype=bool)
            else:
                kind, col = "float", np.full((self.n, *shape), np.nan)
            self._cols[key], self._kind[key] = col, kind
        return col

    def put_rows(self, key: str, start: int, values: np.ndarray, present: np.ndarray) -> None:
        """Rows start.. of ``key`` from a chunk; only rows where ``present`` are written."""
        if not present.any():
            return
        col = self._column(key, values[int(np.argmax(present))])
        if self._kind[key] == "str":
            col, values = self._fit(key, values)
        if present.all():  # the usual case: a contiguous block, no index arrays
            col[start : start + len(present)] = values
            return
        idx = start + np.flatnonzero(present)
        col[idx] = values[present]

    def put_step(self, k: int, info: dict[str, Any]) -> None:
        for key, value in info.items():
            if value is None:
                continue
            col = self._column(key, value)
            if self._kind[key] == "str":
                col, value = self._fit(key, value)
            col[k] = value

    def _fit(self, key: str, values: Any) -> tuple[np.ndarray, np.ndarray]:
        """(the str column of ``key``, wide enough for ``values``; values as str array)."""
        arr = np.asarray(values)
        if arr.dtype.kind != "U":
            arr = arr.astype(str)
        col = self._cols[key]
        if arr.dtype.itemsize > col.dtype.itemsize:
            col = self._cols[key] = col.astype(arr.dtype)
        return col, arr

    def finish(self) -> dict[str, np.ndarray]:
        """key -> array of N rows (str columns as NumPy str arrays)."""
        return dict(self._cols)
