"""Per-method numbers of a study database: rates with Wilson intervals, means, timing.

- feasibility rate: rollouts in which no QP was certified infeasible (none for a method
  that solved no QP in any rollout, e.g. ``unfiltered``);
- safety-violation rate: rollouts with min b < 0, b checked at every sample and at three
  points inside every step;
- intervention: ||u - u_nom||, averaged over the steps of a rollout, then over rollouts;
- time per step: the median over rollouts of each rollout's mean closed-loop step; with
  the compiled engines (metrics.engine ``rollout`` or ``rollout_batch``) it is the
  compiled loop's, for a batch its wall time per step divided by the batch size.

Rates carry Wilson score 95 % intervals, which stay inside [0, 1] and behave at 0 and n.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hocbf.errors import StudyDatabaseError
from hocbf.studies.rollout import starts_where_theorem1_applies
from hocbf.studies.store import StudyStore

Z_95 = 1.959963984540054  # standard normal quantile of 0.975


def wilson_interval(k: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (n >= 1)."""
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k={k}, n={n}")
    p = k / n
    denom = 1 + z**2 / n
    centre = (p + z**2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denom
    # at k = 0 and k = n the ends are exactly 0 and 1; round-off would move them
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return low, high


@dataclass(frozen=True)
class Rate:
    """k of n, with its Wilson 95 % interval (NaN, and "-" as text, for n = 0)."""

    k: int
    n: int

    @property
    def value(self) -> float:
        return self.k / self.n if self.n else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.k, self.n) if self.n else (math.nan, math.nan)

    def __str__(self) -> str:
        if not self.n:
            return "-"
        lo, hi = self.interval
        return f"{100 * self.value:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] ({self.k}/{self.n})"


@dataclass(frozen=True)
class MethodSummary:
    """One method's numbers over its rollouts with status "ok" (errors counted apart)."""

    method: str
    rollouts: int
    errors: int
    feasible: Rate | None  # None: no QP was solved in any rollout
    unsafe: Rate
    infeasible_qps_mean: float
    intervention_mean: float
    min_b_min: float
    min_b_median: float
    max_abs_u: float
    step_us_median: float
    solve_us_median: float | None
    engine: str = "simulate"  # what ran the rollouts: "simulate", "rollout_batch", or a mix

    def row(self) -> dict[str, Any]:
        """Plain values for the CSV."""
        out: dict[str, Any] = {"method": self.method, "rollouts": self.rollouts}
        out["errors"] = self.errors
        for name, rate in (("feasible", self.feasible), ("unsafe", self.unsafe)):
            lo, hi = rate.interval if rate else (None, None)
            out.update(
                {
                    f"{name}_rate": rate.value if rate else None,
                    f"{name}_ci_low": lo,
                    f"{name}_ci_high": hi,
                }
            )
        for key in (
            "infeasible_qps_mean",
            "intervention_mean",
            "min_b_min",
            "min_b_median",
            "max_abs_u",
            "step_us_median",
            "solve_us_median",
            "engine",
        ):
            out[key] = getattr(self, key)
        return out


def summarize(rows: Sequence[dict[str, Any]], methods: Sequence[str]) -> list[MethodSummary]:
    """One summary per method that has at least one "ok" row, in ``methods`` order."""
    out = []
    for method in methods:
        mine = [r for r in rows if r["method"] == method]
        ok = [r for r in mine if r["status"] == "ok"]
        if not ok:
            continue
        n = len(ok)
        solves = any(r["qp_steps"] > 0 for r in ok)
        solve = [r["solve_us_median"] for r in ok if r["solve_us_median"] is not None]
        out.append(
            MethodSummary(
                method=method,
                rollouts=n,
                errors=len(mine) - n,
                feasible=Rate(sum(r["infeasible_qps"] == 0 for r in ok), n) if solves else None,
                unsafe=Rate(sum(r["min_b"] < 0 for r in ok), n),
                infeasible_qps_mean=float(np.mean([r["infeasible_qps"] for r in ok])),
                intervention_mean=float(np.mean([r["intervention_mean"] for r in ok])),
                min_b_min=float(min(r["min_b"] for r in ok)),
                min_b_median=float(np.median([r["min_b"] for r in ok])),
                max_abs_u=float(max(r["max_abs_u"] for r in ok)),
                step_us_median=float(np.median([r["step_us"] for r in ok])),
                solve_us_median=float(np.median(solve)) if solve else None,
                engine=" + ".join(sorted({engine_of(r) for r in ok})),
            )
        )
    return out


def engine_of(row: dict[str, Any]) -> str:
    """What ran a row (rows written before studies had engines ran ``simulate``)."""
    return row.get("metrics", {}).get("engine", "simulate")


def markdown(summaries: Sequence[MethodSummary], spec: dict[str, Any], n_rows: int) -> str:
    total = spec["n_rollouts"] * len(spec["methods"])
    done = "complete" if n_rows == total else f"INCOMPLETE: {n_rows} of {total} rows"
    randomised = {k: v for k, v in spec["parameters"].items() if v["distribution"] != "fixed"}
    lines = [
        f"# Study `{spec['name'] or spec['family']}`: summary",
        "",
        f"Family `{spec['family']}`, seed {spec['seed']}, {spec['n_rollouts']} rollouts x "
        f"{len(spec['methods'])} methods ({done}).",
        "Randomised: "
        + (", ".join(f"`{k}` {_describe(v)}" for k, v in randomised.items()) or "nothing")
        + ".",
        "",
        "Rates with Wilson 95 % intervals. Feasible: no certified-infeasible QP in the "
        "rollout. Unsafe: min b < 0 (b checked at the samples and inside every step). "
        "Intervention: mean over steps of ||u - u_nom||. Time per step: median over "
        "rollouts of the closed-loop wall time per step (controller, filter, integration). "
        "Engine: what ran the rollouts. With `simulate` the filter call is the median "
        "safety-filter call; with the compiled loop (`rollout`, `rollout_batch`) both times "
        "are the compiled chunks' wall time per step (controller, filter and integration "
        "together; Python-path steps keep their filter call), and for `rollout_batch` the "
        "batch's wall time per step divided by the number of rollouts in the batch.",
        "",
        *table(summaries),
    ]
    return "\n".join(lines) + "\n"


def table(summaries: Sequence[MethodSummary]) -> list[str]:
    """The per-method markdown table."""
    lines = [
        "| method | rollouts | errors | feasible | unsafe | mean infeasible QPs "
        "| mean intervention | min b (min / median) | max abs u | time per step [us] "
        "| filter call [us] | engine |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        solve = "-" if s.solve_us_median is None else f"{s.solve_us_median:.0f}"
        lines.append(
            f"| {s.method} | {s.rollouts} | {s.errors} | {s.feasible or 'n/a (no QP solved)'} "
            f"| {s.unsafe} | {s.infeasible_qps_mean:.3g} | {s.intervention_mean:.4g} "
            f"| {s.min_b_min:.4g} / {s.min_b_median:.4g} | {s.max_abs_u:.4g} "
            f"| {s.step_us_median:.0f} | {solve} | {s.engine} |"
        )
    return lines


def by_start(rows: Sequence[dict[str, Any]], methods: Sequence[str]) -> str:
    """The table split by whether x0 satisfies the proposed method's assumptions.

    Theorem 1 needs b_F(x0) > 0 and x0 inside the HOCBF (and energy-barrier) safe sets; a
    start outside them is a stress test of Remark 2, not a test of the theorem.
    """
    start = {
        r["rollout_index"]: starts_where_theorem1_applies(r["metrics"]["start"])
        for r in rows
        if r["status"] == "ok" and "start" in r["metrics"]
    }
    if not start:  # a family without start margins (most user families): no split
        return ""
    inside = sum(start.values())
    lines = [
        "## By start state",
        "",
        f"{inside} of {len(start)} rollouts start where the proposed method's assumptions "
        "hold (b_i >= 0, psi_1^i >= 0, b_D^i >= 0 and b_F^i > 0 at x0 for every obstacle: "
        "Theorem 1 applies from t = 0); the others start where it does not, and Remark 2 "
        "has to restore b_F > 0.",
    ]
    if 0 < inside < len(start):  # with one group empty the table above is that group's
        for label, flag in (("Start where Theorem 1 applies", True), ("Start outside", False)):
            subset = [r for r in rows if start.get(r["rollout_index"]) is flag]
            lines += ["", f"### {label}", "", *table(summarize(subset, methods))]
    return "\n".join(lines) + "\n"


def csv_text(summaries: Sequence[MethodSummary]) -> str:
    buffer = io.StringIO()
    rows = [s.row() for s in summaries]
    if rows:
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return buffer.getvalue()


def write_summary(db: str | Path, out: str | Path | None = None) -> str:
    """Write summary.md, summary.csv and the plots of ``db`` into ``out``; return the text.

    ``out`` defaults to ``<db without suffix>-summary`` beside the database. A damaged
    store (SQLite's integrity check fails, row counts disagree, or a row does not decode)
    raises StudyDatabaseError naming the damage; nothing is written then.
    """
    from hocbf.studies.plots import plot_min_b, plot_rates

    db = Path(db)
    out = Path(out) if out is not None else db.with_name(db.stem + "-summary")
    with StudyStore.open(db) as store:
        count = store.check_intact()  # a damaged store is reported, not summarised
        spec, rows = store.spec, store.rows()
    if len(rows) != count:
        raise StudyDatabaseError(f"{db}: {count} rows counted but {len(rows)} read: damaged")
    summaries = summarize(rows, spec["methods"])
    split = by_start(rows, spec["methods"])
    text = markdown(summaries, spec, len(rows)) + ("\n" + split if split else "")
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.md").write_text(text)
    (out / "summary.csv").write_text(csv_text(summaries))
    written = []
    if summaries:
        written.append(plot_rates(summaries, out / "rates.png"))
        written.append(plot_min_b(rows, spec["methods"], out / "min_b.png"))
    files = ", ".join(p.name for p in [out / "summary.md", out / "summary.csv", *written])
    return text + f"\nwrote {files} to {out}\n"


def _describe(dist: dict[str, Any]) -> str:
    order = ("value", "values", "low", "high", "mean", "std")
    keys = sorted((k for k in dist if k != "distribution"), key=order.index)
    params = ", ".join(f"{k}={dist[k]}" for k in keys)
    return f"{dist['distribution']}({params})"
