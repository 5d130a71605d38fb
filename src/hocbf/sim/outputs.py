"""Named columns stacked into one output vector of a compiled step, read back per chunk."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from hocbf.core.symbolic import to_sx


class Outputs:
    """Named SX/MX columns stacked into one vector; ``take`` reads them back per step."""

    def __init__(self) -> None:
        self._exprs: list[Any] = []
        self.slices: dict[str, slice] = {}
        self._size = 0

    def add(self, name: str, expr: Any) -> None:
        col = ca.vec(expr if isinstance(expr, (ca.SX, ca.MX)) else to_sx(expr, name))
        self.slices[name] = slice(self._size, self._size + col.numel())
        self._size += col.numel()
        self._exprs.append(col)

    @property
    def size(self) -> int:
        return self._size

    def vector(self) -> Any:
        return ca.vertcat(*self._exprs) if self._exprs else ca.SX(0, 1)

    def take(self, name: str, out: np.ndarray) -> np.ndarray:
        """Columns of ``name`` from a (L, size) chunk of output rows: (L, width)."""
        return out[:, self.slices[name]]
