"""Per-step diagnostics of a run in preallocated typed columns, one per info key.

A closed loop of N steps produces one info dict per step (``FilterResult.info``). Kept
as a list of dicts they cost about a kilobyte per step; :class:`InfoTable` writes each
value straight into a column of N rows allocated when its key first appears, so the
memory is that of the final arrays. ``simulate`` fills it step by step (``put``), the
compiled rollout block by block from a chunk's outputs (``put_rows``, ``fill_rows``)
and step by step where it hands a step to Python. A block that covers the whole run
becomes its column (a clean compiled run: one copy, no filler).

Column kinds, fixed by a key's first value (absent steps get the filler):

====================  ===========================  ==========
first value           column                       filler
====================  ===========================  ==========
str (or str array)    NumPy str (widened)          ``""``
bool (or bool array)  bool                         ``False``
enum member           object (the members)         ``None``
number or array       float64, shape (N, *shape)   NaN
====================  ===========================  ==========
"""

from __future__ import annotations

import enum
from typing import Any

import numpy as np

from hocbf.errors import SimulationError

_STR, _BOOL, _ENUM, _FLOAT = "str", "bool", "enum", "float"


class InfoTable:
    """Typed columns of ``n_steps`` rows, filled by steps or blocks of rows (in any order).

    Args:
        n_steps: number of rows N.
    """

    def __init__(self, n_steps: int) -> None:
        self.n = int(n_steps)
        self._cols: dict[str, np.ndarray] = {}
        self._kind: dict[str, str] = {}

    def _column(self, key: str, sample: Any) -> np.ndarray:
        col = self._cols.get(key)
        if col is not None:
            return col
        kind = _kind_of(sample)
        shape = np.shape(sample)
        if kind is _STR:
            # a NumPy str column, widened when a longer value comes: a chunk's block is
            # then one copy, with no Python str per row
            col = np.full((self.n, *shape), "", dtype="<U1")
        elif kind is _BOOL:
            col = np.zeros((self.n, *shape), dtype=bool)
        elif kind is _ENUM:
            col = np.full(self.n, None, dtype=object)
        else:
            col = np.full((self.n, *shape), np.nan)
        self._cols[key], self._kind[key] = col, kind
        return col

    def put(self, k: int, info: dict[str, Any]) -> None:
        """Write step ``k``'s values; None values count as absent.

        Raises:
            SimulationError: a value does not fit its column (another type, or an array
                of another shape than the key's first value); the key and step are named.
        """
        for key, value in info.items():
            if value is None:
                continue
            col = self._column(key, value)
            kind = self._kind[key]
            try:
                if kind is _BOOL:
                    col[k] = value if isinstance(value, np.ndarray) else bool(value)
                elif kind is _STR:
                    if not isinstance(value, (str, np.ndarray)):
                        raise TypeError(f"expected str, got {type(value).__name__}")
                    col, value = self._fit(key, value)
                    col[k] = value
                elif kind is _ENUM:
                    if not isinstance(value, enum.Enum):
                        raise TypeError(f"expected an enum member, got {type(value).__name__}")
                    col[k] = value
                else:
                    col[k] = value
            except (TypeError, ValueError) as err:
                raise SimulationError(
                    f"info[{key!r}] at step {k} does not match the key's first value "
                    f"({kind}, row shape {col.shape[1:]}): got {value!r} ({err})"
                ) from err

    def put_rows(self, key: str, start: int, values: np.ndarray, fresh: bool = False) -> None:
        """Rows start .. start + L - 1 of ``key`` from a chunk's block values (L, ...).

        ``fresh``: values is a new array no one else holds, which may become the column.
        """
        col = self._cols.get(key)
        if col is None and start == 0 and len(values) == self.n:
            # the whole run in one block (a clean compiled run): the column is the block,
            # typed as the column its first row would make and the block be written into
            kind = _BY_DTYPE.get(values.dtype.kind) or _kind_of(values[0])
            if kind is _STR and values.dtype.kind != "U":
                values, fresh = values.astype(str), True
            dtype = values.dtype if kind is _STR else _DTYPES[kind]
            col = values if fresh and values.dtype == dtype else np.array(values, dtype=dtype)
            self._cols[key], self._kind[key] = col, kind
            return
        if col is None:
            col = self._column(key, values[0])
        if self._kind[key] is _STR:
            col, values = self._fit(key, values)
        col[start : start + len(values)] = values

    def fill_rows(self, key: str, start: int, stop: int, value: Any) -> None:
        """Rows start .. stop - 1 of ``key`` set to one value (a chunk's common entry)."""
        col = self._cols.get(key)
        if col is None and start == 0 and stop == self.n and not isinstance(value, np.ndarray):
            kind = _kind_of(value)  # the whole run (see put_rows)
            if kind is _BOOL and value is False:
                col = np.zeros(self.n, dtype=bool)
            else:
                # fill, not np.full: NumPy inspects an enum member slowly when it converts one
                dtype = np.asarray(value).dtype if kind is _STR else _DTYPES[kind]
                col = np.empty(self.n, dtype=dtype)
                col.fill(value)
            self._cols[key], self._kind[key] = col, kind
            return
        if col is None:
            col = self._column(key, value)
        if self._kind[key] is _STR:
            col, value = self._fit(key, value)
        col[start:stop] = value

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
        """key -> array of N rows (str columns as NumPy str arrays), in first-seen order."""
        return dict(self._cols)


_DTYPES = {_BOOL: bool, _ENUM: object, _FLOAT: float}
# the kind the first row of a block of these dtypes fixes (object blocks: see the row)
_BY_DTYPE = {"f": _FLOAT, "i": _FLOAT, "b": _BOOL, "U": _STR}


def _kind_of(sample: Any) -> str:
    """The column kind a key's first value fixes (module docstring)."""
    array = isinstance(sample, np.ndarray)
    if isinstance(sample, str) or (array and sample.dtype.kind in "UO"):
        return _STR
    if isinstance(sample, (bool, np.bool_)) or (array and sample.dtype == bool):
        return _BOOL
    if isinstance(sample, enum.Enum):
        return _ENUM
    return _FLOAT
