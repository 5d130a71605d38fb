"""Typed diagnostics: named entries of one vector a filter's step Function outputs.

Every entry has a fixed shape and kind, so a filter's ``info`` has the same keys, types and
shapes at every step (see the table in docs/diagnostics.md):

* ``float``: float (shape ()) or float64 ndarray;
* ``bool``: bool or bool ndarray (stored as 0/1);
* ``int``: int (shape () only);
* ``code``: str or ndarray of str, stored as an index into the entry's ``names``
  (-1 is the empty string: "does not apply at this step").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

KINDS = ("float", "bool", "int", "code")
_CACHE_LIMIT = 4096  # distinct flag/code combinations kept per entry


@dataclass(frozen=True)
class Entry:
    name: str
    start: int
    size: int
    kind: str
    scalar: bool
    names: tuple[str, ...] = ()

    @property
    def slice(self) -> slice:
        return slice(self.start, self.start + self.size)


class Diagnostics:
    """Layout of a diagnostics vector; ``add`` while building, ``decode`` per step."""

    def __init__(self) -> None:
        self.entries: dict[str, Entry] = {}
        self._exprs: list[ca.SX] = []
        self.size = 0

    def add(
        self,
        name: str,
        expr: Any,
        kind: str = "float",
        names: tuple[str, ...] = (),
        scalar: bool = False,
    ) -> None:
        """Append ``expr`` (SX, any shape; flattened) under ``name``.

        ``scalar`` makes a one-entry value a Python scalar in ``info`` (else an array).
        """
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        if name in self.entries:
            raise ValueError(f"diagnostic {name!r} added twice")
        col = ca.vec(ca.SX(expr))
        if scalar and col.numel() != 1:
            raise ValueError(f"diagnostic {name!r}: a scalar needs one entry, got {col.numel()}")
        self.entries[name] = Entry(name, self.size, col.numel(), kind, scalar, tuple(names))
        self._exprs.append(col)
        self.size += col.numel()

    def vector(self) -> ca.SX:
        return ca.vertcat(*self._exprs) if self._exprs else ca.SX(0, 1)

    def decode(self, values: np.ndarray) -> dict[str, Any]:
        """The ``info`` entries of one step from its (size,) diagnostics vector.

        On the per-step path: each entry's reader is made once (a step decodes ~10 entries
        in a few microseconds).
        """
        readers = self.__dict__.get("_readers")
        if readers is None:
            readers = self._readers = [(e.name, _reader(e)) for e in self.entries.values()]
        # scalars from a list of Python floats, arrays as views of one fresh copy: both
        # cheaper than NumPy scalars or an array per entry
        v, a = values.tolist(), values.copy()
        return {name: read(v, a) for name, read in readers}

    def decode_rows(self, values: np.ndarray) -> dict[str, np.ndarray]:
        """Per-step arrays from an (L, size) block of diagnostics rows (a rollout chunk).

        Float entries are views of ``values`` (the caller copies them into its columns);
        the others are new arrays. Each entry's row reader is made once.
        """
        readers = self.__dict__.get("_row_readers")
        if readers is None:
            readers = self._row_readers = [(e.name, _row_reader(e)) for e in self.entries.values()]
        return {name: read(values) for name, read in readers}


def _reader(e: Entry) -> Any:
    """(values as a list, a copy as an array) -> the entry's typed value (module docstring)."""
    i, j = e.start, e.start + e.size
    if e.kind == "float":
        return (lambda v, a: v[i]) if e.scalar else (lambda v, a: a[i:j])
    if e.kind == "bool":
        return (lambda v, a: v[i] > 0.5) if e.scalar else _cached(i, j, None)
    if e.kind == "int":
        return lambda v, a: int(v[i])
    table = ("", *e.names)  # code -1 -> ""
    if e.scalar:
        return lambda v, a: table[int(v[i]) + 1]
    width = max(len(n) for n in table) or 1
    return _cached(i, j, lambda key: [table[int(c) + 1] for c in key], f"<U{width}")


def _cached(i: int, j: int, convert: Any, dtype: Any = bool) -> Any:
    """A reader of entries i:j through a cache of read-only arrays: flags and codes take
    few distinct values, so one array serves every step that repeats them."""
    cache: dict[tuple[float, ...], np.ndarray] = {}

    def read(v: list[float], a: np.ndarray) -> np.ndarray:
        key = tuple(v[i:j])
        hit = cache.get(key)
        if hit is None:
            if dtype is bool:
                hit = np.array([c > 0.5 for c in key], dtype=bool)
            else:
                hit = np.array(convert(key), dtype=dtype)
            hit.setflags(write=False)
            if len(cache) < _CACHE_LIMIT:
                cache[key] = hit
        return hit

    return read


def _row_reader(e: Entry) -> Any:
    """(L, size) rows -> the entry's (L,) or (L, size_e) column, typed as :func:`_reader`
    types one step (bool > 0.5, int truncated, codes as str of the width they need)."""
    cols: Any = e.start if e.scalar else slice(e.start, e.start + e.size)
    if e.kind == "float":
        return lambda rows: rows[:, cols]
    if e.kind == "bool":
        return lambda rows: rows[:, cols] > 0.5
    if e.kind == "int":
        return lambda rows: rows[:, cols].astype(int)
    # codes: index into ("", *names) (code -1 -> ""); the str width is that of the
    # longest name present, as a column of the same values written one by one would be
    table = ("", *e.names)
    lengths = np.array([max(1, len(n)) for n in table])
    tables: dict[int, np.ndarray] = {}

    def read(rows: np.ndarray) -> np.ndarray:
        idx = rows[:, cols].astype(int) + 1
        width = int(lengths.take(idx).max(initial=1))
        hit = tables.get(width)
        if hit is None:
            hit = tables[width] = np.array(table, dtype=f"<U{width}")
        return hit.take(idx)

    return read
