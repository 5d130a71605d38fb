"""A league: many study specs (benchmarks) run with every method, one table out.

A :class:`Benchmark` is a study spec as data (a family, a seed, rollouts, parameters)
plus the methods that do not apply to it and why. :func:`run_league` runs each through
:func:`hocbf.studies.run.run_study` (the same engine, store, backends and resume as
``hocbf study``) into ``<out>/<name>.sqlite``, writes each spec as TOML beside it (so any
cell is ``hocbf study <out>/specs/<name>.toml --plugin ...``), and reduces the rows to
one :class:`Cell` per (benchmark, method): feasibility and safety rates with Wilson 95 %
intervals, min b, intervention, the largest input jump, step times, and the same rates
split by whether x0 lay in the method's own certified set.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hocbf.studies.backends import LocalBackend
from hocbf.studies.run import run_study
from hocbf.studies.spec import parse_spec
from hocbf.studies.store import StudyStore
from hocbf.studies.summary import Rate

# rows written by the last run_league per benchmark (0: every row was in the database)
WRITTEN: dict[str, int] = {}


@dataclass(frozen=True)
class Benchmark:
    """One benchmark of a league: ``spec`` is a study spec as data (the TOML's tables as
    dicts); ``quick_rollouts`` replaces its n_rollouts under ``quick``; ``not_applicable``
    maps a method absent from the family to the reason."""

    name: str
    title: str
    spec: dict[str, Any]
    quick_rollouts: int
    not_applicable: dict[str, str] = field(default_factory=dict)

    def spec_data(self, quick: bool) -> dict[str, Any]:
        data = dict(self.spec, name=self.name)
        if quick:
            data["n_rollouts"] = self.quick_rollouts
        return data


@dataclass(frozen=True)
class Cell:
    """One (benchmark, method): rates over its ``ok`` rows, and the split by certified set
    (``inside``/``outside``: None when the method has no certified set)."""

    benchmark: str
    method: str
    rows: int
    errors: int
    feasible: Rate
    safe: Rate
    min_b: float
    intervention: float
    u_jump_max: float
    step_p50_us: float
    step_p99_us: float
    inside: tuple[Rate, Rate] | None
    outside: tuple[Rate, Rate] | None
    engine: str

    def as_dict(self) -> dict[str, Any]:
        out = {k: v for k, v in self.__dict__.items() if not isinstance(v, (Rate, tuple))}
        for key in ("feasible", "safe"):
            rate = getattr(self, key)
            out[key] = {"k": rate.k, "n": rate.n, "wilson95": list(rate.interval)}
        for key in ("inside", "outside"):
            split = getattr(self, key)
            out[key] = None if split is None else {
                "feasible": [split[0].k, split[0].n], "safe": [split[1].k, split[1].n]
            }  # fmt: skip
        return out


def reduce_rows(
    benchmark: str, method: str, rows: Sequence[dict], certified: Callable[[str, dict], Any]
) -> Cell:
    """The cell of ``rows`` (one method's rows of one benchmark)."""
    ok = [r for r in rows if r["status"] == "ok"]
    feasible = [r["infeasible_qps"] == 0 for r in ok]
    safe = [r["min_b"] >= 0 for r in ok]
    where = [certified(method, r["metrics"]) for r in ok]

    def rates(mask):
        idx = [i for i, m in enumerate(where) if m is mask]
        return Rate(sum(feasible[i] for i in idx), len(idx)), Rate(
            sum(safe[i] for i in idx), len(idx)
        )

    has_set = any(w is not None for w in where)

    def stat(key, fn):
        vals = [r["metrics"].get(key) for r in ok]
        vals = [v for v in vals if v is not None]
        return float(fn(vals)) if vals else math.nan

    engines = sorted({r["metrics"].get("engine", "?") for r in ok})
    return Cell(
        benchmark, method, len(rows), len(rows) - len(ok),
        Rate(sum(feasible), len(ok)), Rate(sum(safe), len(ok)),
        min((r["min_b"] for r in ok), default=math.nan),
        float(np.mean([r["intervention_mean"] for r in ok])) if ok else math.nan,
        stat("u_jump_max", max), stat("step_p50_us", np.median), stat("step_p99_us", max),
        rates(True) if has_set else None, rates(False) if has_set else None,
        "+".join(engines),
    )  # fmt: skip


def spec_toml(data: dict[str, Any]) -> str:
    """A spec (as data) as TOML text that ``hocbf study`` reads back to the same spec."""

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        return repr(v)

    lines = [f"{k} = {value(v)}" for k, v in data.items() if k != "parameters"]
    lines += ["", "[parameters]"]
    lines += [f"{k} = {value(v)}" for k, v in data.get("parameters", {}).items()]
    return "\n".join(lines) + "\n"


def run_league(
    benchmarks: Sequence[Benchmark],
    out: str | Path,
    certified: Callable[[str, dict], Any],
    plugins: tuple[str, ...] = (),
    quick: bool = False,
    workers: int | None = None,
    stream: TextIO | None = None,
) -> dict[str, list[Cell]]:
    """Run (or resume) every benchmark into ``out`` and reduce it to cells, per benchmark
    in the family's method order. ``certified(method, metrics)``: whether a row's x0 lies
    in the method's certified set (None: no such set)."""
    out = Path(out)
    (out / "specs").mkdir(parents=True, exist_ok=True)
    # one pool for every benchmark: its workers keep their filters and compiled loops
    executor = LocalBackend(workers, plugins, persistent=True)
    try:
        return _run_all(benchmarks, out, certified, plugins, quick, executor, stream)
    finally:
        executor.close()


def _run_all(benchmarks, out, certified, plugins, quick, executor, stream):
    tables: dict[str, list[Cell]] = {}
    for bench in benchmarks:
        data = bench.spec_data(quick)
        suffix = "-quick" if quick else ""
        (out / "specs" / f"{bench.name}{suffix}.toml").write_text(spec_toml(data))
        spec = parse_spec(data, source=bench.name)
        db = out / f"{bench.name}{suffix}.sqlite"
        written = run_study(spec, db, plugins=plugins, stream=stream, executor=executor).written
        WRITTEN[bench.name] = written
        with StudyStore.open(db) as store:
            rows = store.rows()
        tables[bench.name] = [
            reduce_rows(bench.name, m, [r for r in rows if r["method"] == m], certified)
            for m in spec.methods
        ]
    return tables
