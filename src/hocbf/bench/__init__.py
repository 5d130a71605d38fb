"""`hocbf bench`: every filter's per-step cost next to reference implementations, in one run.

    hocbf bench [--json FILE] [--quick]

Rows are the cases of :data:`hocbf.bench.cases.CASES` (median and p99 per step over the
same seeded states for every implementation; ratio = median / the hocbf row of the same
problem and filter), then the closed-loop cost per step and the fixed cost of one
``hocbf.rollout`` call (:mod:`hocbf.bench.rollout_cost`), ``hocbf reproduce``'s wall time,
the peak memory of a 10-minute rollout and how the cost grows with the number of HOCBF
rows and the horizon. ``--quick`` shrinks every sample (for tests; not for numbers).
The 10-minute rollout runs in a child process alongside ``hocbf reproduce`` (two cores).
"""

from __future__ import annotations

import importlib.util
import json
import sys
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hocbf.bench import robots, scale, studies
from hocbf.bench.cases import CASES, HOCBF_IMPL, PROBLEMS, Case
from hocbf.bench.problems import Problem
from hocbf.bench.report import print_report
from hocbf.bench.robust import robust_targets
from hocbf.bench.timing import machine, summary_us, time_calls

# The targets of issues 6 and 10, checked on the rows named here.
TARGETS = (
    ("arm1", "feasibility", "median_us", 10.0),
    ("arm1", "feasibility", "p99_us", 30.0),
    ("arm2", "type2", "median_us", 15.0),
    ("arm2", "type2", "p99_us", 40.0),
)
# Issues 10 and 22: the arm's QP (55) step at most these many times the bare daqp.solve.
DAQP_RATIO_TARGET = 1.5
DAQP_RATIO_TARGET_22 = 1.2


def run_bench(
    quick: bool = False,
    json_path: Path | None = None,
    stream: TextIO | None = None,
    reproduce: bool | None = None,
    cases: list[Case] | None = None,
) -> dict[str, Any]:
    """Run the benchmark, print the report to ``stream``, optionally write JSON.

    Args:
        quick: small samples and horizons (seconds instead of minutes; numbers are rough).
        json_path: where to write the results.
        reproduce: time ``hocbf reproduce`` (default: only when not ``quick``).
        cases: the rows to run (default :data:`CASES`).
    """
    started = time.perf_counter()
    n = 100 if quick else 3000
    reproduce = (not quick) if reproduce is None else reproduce
    problems = {key: Problem(kind, count, n) for key, (kind, count) in PROBLEMS.items()}
    result: dict[str, Any] = {
        "machine": machine(),
        "command": "hocbf bench" + (" --quick" if quick else ""),
        "quick": quick,
        "samples_per_case": n,
    }
    result["rounds"] = 1 if quick else 5
    result["cases"], result["skipped"] = _run_cases(cases or CASES, problems, result["rounds"])
    result["targets"] = _targets(result["cases"]) + _daqp_ratio_target(result["cases"])
    result["targets"] += robust_targets(result["cases"])
    result["export"] = _export_row(problems["arm1"], quick)
    result["robots"] = robots.panda_rows(100 if quick else 3000)
    result["targets"] += _robot_targets(result["robots"])
    result["type2_overlap"] = studies.type2_overlap_steps(100 if quick else 2000)
    result["targets"] += _overlap_targets(result["type2_overlap"])
    result["rollout"] = studies.rollout_per_step(0.2 if quick else 8.0)  # case 1: 8 s
    result["targets"] += _rollout_targets(result["rollout"])
    # imported here: ``python -m hocbf.bench.rollout_cost`` runs it as a script
    from hocbf.bench import rollout_cost

    result["rollout_cost"] = rollout_cost.rows(quick)  # issue 22: fixed cost per call
    result["targets"] += rollout_cost.targets(result["rollout_cost"])
    result["scaling"] = {
        "rows": studies.scaling_rows(
            (1, 3) if quick else (1, 2, 5, 10, 20, 50), 30 if quick else 1000
        ),
        "horizon": studies.scaling_horizon((0.2, 0.5) if quick else (1.0, 10.0, 30.0)),
        "barriers": scale.scale_rows(
            scale.COUNTS[:2] if quick else scale.COUNTS, 30 if quick else 500
        ),
    }
    result["scaling"]["barrier_slopes"] = scale.scale_slopes(result["scaling"]["barriers"])
    result["targets"] += scale.scale_targets(result["scaling"]["barriers"])
    # The whole-run figures last: the 10-minute rollout runs in a child process on the
    # second core while ``hocbf reproduce`` runs in another.
    memory = studies.RolloutMemory(1.0 if quick else 600.0)
    result["reproduce"] = (
        studies.reproduce_wall() if reproduce else {"skipped": "--quick (or not asked for)"}
    )
    result["memory"] = memory.result()
    result["memory"]["concurrent_with"] = "hocbf reproduce" if reproduce else "nothing"
    result["total_s"] = time.perf_counter() - started
    if json_path is not None:  # first: a report that fails loses no measurement
        Path(json_path).write_text(json.dumps(result, indent=2, default=_jsonable))
    print_report(result, stream or sys.stdout)
    return result


def _daqp_ratio_target(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """arm QP (55) median against DAQP_RATIO_TARGET x the bare daqp.solve median."""
    by = {(r["problem_key"], r["filter"], r["implementation"]): r for r in rows}
    step = by.get(("arm1", "feasibility", HOCBF_IMPL))
    raw = by.get(("arm1", "feasibility", "daqp.solve only"))
    if step is None or raw is None:
        return []
    return [{
        "case": f"arm1 feasibility hocbf <= {ratio}x daqp.solve",
        "statistic": "median_us", "value_us": step["median_us"],
        "limit_us": ratio * raw["median_us"],
        "met": bool(step["median_us"] <= ratio * raw["median_us"]),
    } for ratio in (DAQP_RATIO_TARGET, DAQP_RATIO_TARGET_22)]  # fmt: skip


def _robot_targets(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Issue 22: the Panda's QP (55) at most 1.4x daqp.solve and 2 us exported."""
    out = []
    for r in rows:
        if "daqp_ratio_target" not in r:
            continue
        limit = r["daqp_ratio_target"] * r["daqp_median_us"]
        out.append({"case": f"panda7 QP (55) <= {r['daqp_ratio_target']}x daqp.solve",
                    "statistic": "median_us", "value_us": r["median_us"], "limit_us": limit,
                    "met": r["daqp_ratio_met"]})  # fmt: skip
        ex = r.get("export", {})
        if "export_median_ns" in ex:
            out.append({"case": "panda7 QP (55) exported C step", "statistic": "median_us",
                        "value_us": ex["export_median_ns"] / 1e3,
                        "limit_us": ex["target_ns"] / 1e3, "met": ex["met"]})  # fmt: skip
    return out


def _overlap_targets(row: dict[str, Any]) -> list[dict[str, Any]]:
    """Issue 10: a Type-2 overlap step (joint QP feasible) <= 15 us median, p99 <= 40 us."""
    return [
        {"case": "arm case 2 Type-2, overlap steps", "statistic": stat, "value_us": row[stat],
         "limit_us": limit, "met": bool(row[stat] <= limit)}
        for stat, limit in (("median_us", 15.0), ("p99_us", 40.0))
    ]  # fmt: skip


def _export_row(problem: Problem, quick: bool) -> dict[str, Any]:
    """The arm's QP (55) as exported C beside flt.solve on the same states (issue 13)."""
    from hocbf.bench.cases import feasibility
    from hocbf.export import time_filter_export

    rows = np.array([np.concatenate([[t], x, u]) for t, x, u in problem.samples])
    try:
        return {"problem": problem.name, **time_filter_export(
            feasibility(problem), rows, repeat=3 if quick else 20)}  # fmt: skip
    except Exception as err:  # no compiler or make here: reported, not fatal
        return {"problem": problem.name, "error": f"{type(err).__name__}: {err}"}


def _run_cases(
    cases: list[Case], problems: dict[str, Problem], rounds: int
) -> tuple[list[dict[str, Any]], list[dict[str, str]]]:
    """Time every case on its problem's states, in ``rounds`` interleaved slices.

    Each round times one slice of the states for every case in turn, so a burst of
    outside load is spread over all rows instead of landing on one.
    """
    skipped: list[dict[str, str]] = []
    built: list[tuple[Case, Any, float]] = []
    for case in cases:
        absent = [m for m in case.requires if not _importable(m)]
        if absent:
            skipped.append({"case": case.name, "reason": f"not installed: {', '.join(absent)}"})
            continue
        try:
            t0 = time.perf_counter()
            step = case.build(problems[case.problem])
            built.append((case, step, time.perf_counter() - t0))
        except Exception as err:  # a row that cannot be built is reported, not fatal
            skipped.append({"case": case.name, "reason": f"{type(err).__name__}: {err}"})
    times: dict[int, list[np.ndarray]] = {i: [] for i in range(len(built))}
    outs: dict[int, list[Any]] = {i: [] for i in range(len(built))}
    failed: set[int] = set()
    for r in range(rounds):
        for i, (case, step, _) in enumerate(built):
            if i in failed:
                continue
            samples = problems[case.problem].samples
            chunk = samples[r * len(samples) // rounds : (r + 1) * len(samples) // rounds]
            try:
                t, out = time_calls(step, chunk, keep=True)
            except Exception as err:  # a row that cannot run is reported, not fatal
                skipped.append({"case": case.name, "reason": f"{type(err).__name__}: {err}"})
                failed.add(i)
                continue
            times[i].append(t)
            outs[i].extend(out)
    rows: list[dict[str, Any]] = []
    answers: dict[tuple[str, str], list[np.ndarray | None]] = {}
    medians: dict[tuple[str, str], float] = {}
    # hocbf rows first, so every other row has its comparison at hand
    order = sorted(range(len(built)), key=lambda i: built[i][0].implementation != HOCBF_IMPL)
    for i in order:
        if i in failed:
            continue
        case, _, build_s = built[i]
        problem = problems[case.problem]
        us = _inputs(outs[i])
        row: dict[str, Any] = {
            "problem": problem.name,
            "problem_key": case.problem,
            "filter": case.filter,
            "implementation": case.implementation,
            **summary_us(np.concatenate(times[i])),
            "build_s": build_s,
        }
        if case.implementation == HOCBF_IMPL and case.compare_to is None:
            answers[case.key] = us
            medians[case.key] = row["median_us"]
        ref = case.reference_key
        if ref in medians:
            row["ratio"] = row["median_us"] / medians[ref]
            if ref == case.key and case.implementation != HOCBF_IMPL:
                row["max_abs_du"] = _largest_difference(us, answers[ref])
        rows.append(row)
    return rows, skipped


def _importable(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def _inputs(out: list[Any]) -> list[np.ndarray | None]:
    """The applied input of each step (None where no optimal QP answer exists)."""
    us: list[np.ndarray | None] = []
    for r in out:
        status = getattr(r, "status", None)
        if status is not None:
            ok = status.name in ("OPTIMAL", "NOT_ACTIVE")
            us.append(np.asarray(r.u) if ok else None)
        else:
            us.append(None if r is None else np.asarray(r))
    return us


def _largest_difference(a: list[np.ndarray | None], b: list[np.ndarray | None]) -> float:
    diffs = [
        float(np.abs(x - y).max())
        for x, y in zip(a, b, strict=True)
        if x is not None and y is not None
    ]
    return max(diffs) if diffs else float("nan")


ROLLOUT_TARGET_US = 5.0  # issue 6: compiled case-1 closed loop, per step


# Issue 10: the compiled rollout with the plain filter (QP 13) on the arm.
ROLLOUT_PLAIN_TARGET_US = 2.5


def _rollout_targets(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for r in rows:
        if r["rollout"] != "hocbf.rollout":
            continue
        limit = ROLLOUT_TARGET_US if r["method"] == "proposed" else ROLLOUT_PLAIN_TARGET_US
        out.append({
            "case": f"arm case 1 / hocbf.rollout {r['method']} (compiled loop reused)",
            "statistic": "per_step_us", "value_us": r["per_step_us"], "limit_us": limit,
            "met": r["per_step_us"] < limit,
        })  # fmt: skip
    return out


def _targets(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for key, flt, stat, limit in TARGETS:
        match = [
            r
            for r in rows
            if (r["problem_key"], r["filter"]) == (key, flt) and r["implementation"] == HOCBF_IMPL
        ]
        if not match:
            continue
        value = match[0][stat]
        out.append(
            {
                "case": f"{match[0]['problem']} / {flt}",
                "statistic": stat,
                "value_us": value,
                "limit_us": limit,
                "met": value < limit,
            }
        )
    return out


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)
