"""Tables of the authority sweep (studies/authority.py): rates with Wilson intervals."""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hocbf.paper.authority import RunRecord
from hocbf.studies.summary import wilson_interval


def rate(successes: int, n: int) -> str:
    """``k/n [lo, hi] %``: the count and its 95 % Wilson interval in percent."""
    if not n:
        return "-"
    lo, hi = wilson_interval(successes, n)
    return f"{successes}/{n} [{100 * lo:.2f}, {100 * hi:.2f}] %"


def write_csv(records: Sequence[RunRecord], path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = [f.name for f in dataclasses.fields(RunRecord)]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        w.writeheader()
        w.writerows(dataclasses.asdict(r) for r in records)
    return path


def _finite_max(values) -> float:
    v = np.asarray(list(values), dtype=float)
    v = v[np.isfinite(v)]
    return float(v.max()) if v.size else math.nan


def summary_markdown(records: Sequence[RunRecord], wall_s: float) -> str:
    """Per system, per start split (Theorem 1's assumptions hold / not), per method: the
    feasible-run and safe-run rates with 95 % Wilson intervals and the other metrics."""
    lines = [
        "## Authority sweep: the bounds bind",
        "",
        f"{len(records)} runs, {wall_s:.0f} s wall. u_max = ratio x the HOCBF row's peak "
        "requirement max(0, c)/||a||_1 along QP (13)'s run at the base bound. Rates: runs "
        "with no certified-infeasible QP / with min b >= 0 (samples and between them), 95 % "
        "Wilson intervals.",
        "",
    ]
    header = (
        "| method | runs | feasible runs | safe runs | infeasible steps | max input jump "
        "| median max jump | b_F zero crossings | k_F max | mean intervention | step [us] |"
    )
    for system in sorted({r.system for r in records}):
        for holds in (True, False):
            group = [r for r in records if r.system == system and r.assumptions_hold == holds]
            if not group:
                continue
            label = "hold" if holds else "do not hold"
            lines += [f"### {system}: Theorem 1's assumptions {label} at x0", "", header,
                      "|" + "---|" * 11]  # fmt: skip
            for method in dict.fromkeys(r.method for r in group):
                rs = [r for r in group if r.method == method]
                n = len(rs)
                jumps = [r.max_input_jump for r in rs]
                lines.append(
                    f"| {method} | {n} | {rate(sum(r.feasible for r in rs), n)} | "
                    f"{rate(sum(r.safe for r in rs), n)} | "
                    f"{sum(r.infeasible_steps for r in rs)}/{sum(r.n_steps for r in rs)} | "
                    f"{max(jumps):.3g} | {float(np.median(jumps)):.3g} | "
                    f"{sum(r.b_F_zero_crossings for r in rs)} | "
                    f"{_finite_max(r.k_F_max for r in rs):.3g} | "
                    f"{float(np.mean([r.intervention for r in rs])):.3g} | "
                    f"{float(np.nanmedian([r.step_us for r in rs])):.0f} |"
                )
            lines.append("")
    lines += _by_ratio(records)
    return "\n".join(lines) + "\n"


def _by_ratio(records: Sequence[RunRecord]) -> list[str]:
    """Safe runs per method and ratio (all starts), one table per system."""
    out = []
    for system in sorted({r.system for r in records}):
        rs = [r for r in records if r.system == system]
        ratios = sorted({r.ratio for r in rs})
        out += [f"### {system}: safe runs / feasible runs by authority ratio", "",
                "| method | " + " | ".join(f"ratio {x:g}" for x in ratios) + " |",
                "|---|" + "---|" * len(ratios)]  # fmt: skip
        for method in dict.fromkeys(r.method for r in rs):
            cells = []
            for x in ratios:
                g = [r for r in rs if r.method == method and r.ratio == x]
                cells.append(f"{sum(r.safe for r in g)}/{sum(r.feasible for r in g)}/{len(g)}")
            out.append(f"| {method} | " + " | ".join(cells) + " |")
        out.append("")
    return out
