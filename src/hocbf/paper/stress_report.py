"""The results of a stress sweep (:mod:`hocbf.paper.stress`): one :class:`CellResult` per
cell and method, the :class:`StressResult` of a sweep, its CSV and markdown summary.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from hocbf.paper.stress import Sweep

NO_QP_METHODS = ("unfiltered",)  # methods without a QP: no infeasibility to count
CSV_COLUMNS = (
    "x_name",
    "x",
    "y_name",
    "y",
    "method",
    "infeasible_fraction",
    "infeasible_steps",
    "n_steps",
    "min_b",
    "min_clearance",
    "b_D0",
    "remark2_steps",
    "max_abs_u",
    "rms_tracking_error",
    "wall_s",
)


@dataclass(frozen=True)
class CellResult:
    """One (cell, method) run.

    Attributes:
        ix, iy: grid indices; x, y: axis values.
        method: method name.
        infeasible_steps: steps whose QP was certified infeasible, of ``n_steps``.
        min_b: min over the run (samples and between them) and obstacles of b_i [m^2].
        min_clearance: the same as a distance, min_i (|p - c_i| - r_i) [m].
        b_D0: min_i of the energy barrier b_D,i = -1/2 qd^T M qd + alpha_e,i b_i at x(0)
            (eq. 49); < 0 means the proposed method starts outside its safe set, where
            its guarantee does not apply. The same for every method of a cell.
        remark2_steps: steps where Remark 2 fired.
        max_abs_u: max |u_j| over the run [N m]; rms_tracking_error [rad].
        wall_s: wall time of the run [s] (the only field that is not deterministic).
    """

    ix: int
    iy: int
    x: float
    y: float
    method: str
    infeasible_steps: int
    n_steps: int
    min_b: float
    min_clearance: float
    b_D0: float
    remark2_steps: int
    max_abs_u: float
    rms_tracking_error: float
    wall_s: float

    @property
    def has_qp(self) -> bool:
        return self.method not in NO_QP_METHODS

    @property
    def infeasible_fraction(self) -> float:
        """Fraction of steps with a certified-infeasible QP; NaN for a method without QP."""
        return self.infeasible_steps / self.n_steps if self.has_qp else math.nan

    @property
    def unsafe(self) -> bool:
        return self.min_b < 0.0

    def row(self, x_name: str, y_name: str) -> dict[str, Any]:
        """The CSV row (``CSV_COLUMNS``); infeasibility fields empty without a QP."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        row = {"x_name": x_name, "y_name": y_name, **fields}
        row["infeasible_fraction"] = self.infeasible_fraction if self.has_qp else ""
        if not self.has_qp:
            row["infeasible_steps"] = ""
        return {k: row[k] for k in CSV_COLUMNS}


@dataclass(frozen=True)
class StressResult:
    """Every cell of a sweep run with every method.

    Attributes:
        sweep: the sweep; duration: the horizon used [s].
        x_values (nx,), y_values (ny,): the grid.
        methods: in the order given; cells: ordered by (iy, ix, method).
        wall_s: wall time of the whole sweep [s].
    """

    sweep: Sweep
    duration: float
    x_values: np.ndarray
    y_values: np.ndarray
    methods: tuple[str, ...]
    cells: tuple[CellResult, ...]
    wall_s: float

    def grid(self, method: str, metric: str) -> np.ndarray:
        """(ny, nx) values of ``metric`` (a CellResult field or property) for ``method``."""
        if method not in self.methods:
            raise ValueError(f"method {method!r} not in this result; has {list(self.methods)}")
        out = np.full((len(self.y_values), len(self.x_values)), np.nan)
        for c in self.cells:
            if c.method == method:
                out[c.iy, c.ix] = float(getattr(c, metric))
        return out

    def rows(self) -> list[dict[str, Any]]:
        return [c.row(self.sweep.x.name, self.sweep.y.name) for c in self.cells]


def write_csv(result: StressResult, path: str | Path) -> Path:
    """One row per cell and method, columns :data:`CSV_COLUMNS`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(result.rows())
    return path


def summary_markdown(result: StressResult) -> str:
    """Per method: cells with infeasible QPs, unsafe cells, the worst cell of each."""
    sw = result.sweep
    n_cells = len(result.x_values) * len(result.y_values)
    lines = [
        f"## Sweep `{sw.name}`",
        "",
        f"{sw.description}.",
        f"x: {sw.x.label}, {sw.x.lo:g} to {sw.x.hi:g}; y: {sw.y.label}, {sw.y.lo:g} to "
        f"{sw.y.hi:g}; {len(result.x_values)} x {len(result.y_values)} cells, horizon "
        f"{result.duration:g} s, 1 ms steps; {result.wall_s:.0f} s wall.",
        "",
        "| method | cells with infeasible QPs | max infeasible fraction (at x, y) | "
        "unsafe cells (min b < 0) | lowest min b [m^2] (at x, y) | cells with Remark 2 |",
        "|---|---|---|---|---|---|",
    ]
    for method in result.methods:
        cells = [c for c in result.cells if c.method == method]
        worst_b = min(cells, key=lambda c: c.min_b)
        unsafe = sum(c.unsafe for c in cells)
        remark2 = sum(c.remark2_steps > 0 for c in cells)
        if cells[0].has_qp:
            infeasible = f"{sum(c.infeasible_steps > 0 for c in cells)} / {n_cells}"
            worst_f = max(cells, key=lambda c: c.infeasible_fraction)
            frac = f"{worst_f.infeasible_fraction:.3g} ({worst_f.x:.3g}, {worst_f.y:.3g})"
        else:
            infeasible = frac = "no QP"
        lines.append(
            f"| {method} | {infeasible} | {frac} | {unsafe} / {n_cells} | "
            f"{worst_b.min_b:.4g} ({worst_b.x:.3g}, {worst_b.y:.3g}) | {remark2} / {n_cells} |"
        )
    return "\n".join(lines) + "\n"
