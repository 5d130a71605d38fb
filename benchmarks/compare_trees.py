"""Issue 20's speed check: the hot paths of this tree beside another source tree, one run.

    python -m benchmarks.compare_trees --reference OLD_SRC [--rounds 5] [--study-rounds 2]
        [--core 1] [--json out.json]

Rows (the arm of the paper, case 1, the filter of QP (55)):

- ``flt.solve``: ``hocbf bench``'s arm1 / feasibility / hocbf row (its 3,000 seeded
  states, :func:`hocbf.bench.cases.feasibility`, :func:`hocbf.bench.timing.time_calls`);
- ``rollout``: a 2,000-step ``hocbf.rollout`` of case 1 (the second call: the first
  builds the loop, as in ``hocbf bench``'s rollout row), median of a few calls;
- the exported C step on the same states (``flt.export_c``'s folder, the driver's
  ``--repeat`` median), built by its Makefile and by its CMakeLists.txt;
- ``hocbf study studies/arm.toml`` (2,000 rollouts x 7 methods, one worker): wall time.

Every measurement runs in its own Python with that tree's ``src`` on PYTHONPATH (pinned to
``--core`` with taskset where it exists); the measuring code is this tree's (``hocbf.bench``
modules loaded by path), so both trees are measured the same way. The trees alternate
within each round and the order flips every round, so both see the same machine load.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parents[1]
ROLLOUT_STEPS = 2000
ROLLOUT_CALLS = 5
EXPORT_REPEAT = 20
SAMPLES = 3000  # hocbf bench's samples per case

# The child: loads this file by path and runs one measurement on the hocbf of PYTHONPATH.
_CHILD = """
import importlib.util, json, sys
spec = importlib.util.spec_from_file_location("compare_trees_here", sys.argv[1])
mod = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mod)
import hocbf
print(json.dumps({**mod.MEASURES[sys.argv[2]](), "hocbf": hocbf.__file__}))
"""


def _bench_module(name: str) -> Any:
    """This tree's ``hocbf/bench/<name>.py``, loaded by path (on whichever hocbf imports)."""
    import importlib.util

    if f"bench_here_{name}" in sys.modules:
        return sys.modules[f"bench_here_{name}"]
    path = HERE / "src" / "hocbf" / "bench" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"bench_here_{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def _arm_filter() -> tuple[Any, Any]:
    """``hocbf bench``'s arm1 problem and its QP (55) filter."""
    problem = _bench_module("problems").Problem("arm", 1, SAMPLES)
    return problem, _bench_module("cases").feasibility(problem)


def measure_solve() -> dict[str, Any]:
    """flt.solve on hocbf bench's 3,000 arm states [us per call]."""
    timing = _bench_module("timing")
    problem, flt = _arm_filter()
    times, _ = timing.time_calls(flt.solve, problem.samples)
    return timing.summary_us(times)


def measure_rollout() -> dict[str, Any]:
    """A 2,000-step compiled rollout of case 1 (proposed filter) [ms per call]."""
    import hocbf
    from hocbf.paper.scenarios import get_scenario

    sc = get_scenario("case1")
    flt, ctrl = sc.safety_filter("proposed"), sc.controller()

    def run() -> Any:
        duration = ROLLOUT_STEPS * sc.dt
        return hocbf.rollout(sc.arm.system, ctrl, flt, x0=sc.x0, dt=sc.dt, duration=duration)

    t0 = time.perf_counter()
    traj = run()  # builds (and compiles) the loop
    first = time.perf_counter() - t0
    wall, cpu = [], []
    for _ in range(ROLLOUT_CALLS):
        t0, c0 = time.perf_counter(), time.thread_time()
        traj = run()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    return {
        "median_ms": 1e3 * statistics.median(wall),
        "cpu_median_ms": 1e3 * statistics.median(cpu),
        "steps": int(traj.n_steps),
        "first_call_s": first,
    }


def _export(cmake: bool) -> dict[str, Any]:
    """The exported C step of QP (55) on the same 3,000 states [ns per step]."""
    import numpy as np

    from hocbf.export.driver import build, run_driver
    from hocbf.export.filter_export import export_filter

    problem, flt = _arm_filter()
    rows = np.array([np.concatenate([[t], x, u]) for t, x, u in problem.samples])
    with tempfile.TemporaryDirectory() as tmp:
        export = export_filter(flt, tmp, "bench_filter")
        t0 = time.perf_counter()
        if cmake:
            folder = Path(tmp)
            for cmd in (["cmake", "-S", tmp, "-B", str(folder / "build")],
                        ["cmake", "--build", str(folder / "build")]):  # fmt: skip
                subprocess.run(cmd, check=True, capture_output=True, text=True)
            # where run_driver looks (the Makefile's place)
            shutil.copy(folder / "build" / export.driver.name, export.driver)
        else:
            build(export, jobs=1)
        build_s = time.perf_counter() - t0
        out = run_driver(export, rows, repeat=EXPORT_REPEAT)
    return {"median_ns": out.median_ns, "p99_ns": out.p99_ns, "build_s": build_s}


def measure_export_make() -> dict[str, Any]:
    return _export(cmake=False)


def measure_export_cmake() -> dict[str, Any]:
    return _export(cmake=True)


MEASURES = {
    "solve": measure_solve,
    "rollout": measure_rollout,
    "export_make": measure_export_make,
    "export_cmake": measure_export_cmake,
}
TREES = ("this", "reference")
# row -> (measurement, label, statistic, unit)
ROWS = {
    "solve": ("solve", "arm QP (55) flt.solve, 3,000 states", "median_us", "us"),
    "rollout": ("rollout", f"hocbf.rollout case 1, {ROLLOUT_STEPS:,} steps", "median_ms", "ms"),
    "export_make": ("export_make", "exported C step, Makefile build", "median_ns", "ns"),
    "export_cmake": ("export_cmake", "exported C step, CMake build", "median_ns", "ns"),
    "study": ("study", "hocbf study studies/arm.toml (2,000 x 7), wall", "wall_s", "s"),
    # on a shared core the wall time counts other processes' time slices; CPU does not
    "study_cpu": ("study", "hocbf study studies/arm.toml (2,000 x 7), CPU", "cpu_s", "s"),
}


def _pinned(cmd: list[str], core: int | None) -> list[str]:
    if core is not None and shutil.which("taskset"):
        return ["taskset", "-c", str(core), *cmd]
    return cmd


def _env(src: str) -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=src, MPLBACKEND="Agg")


def run_measure(src: str, name: str, core: int | None, timeout: float) -> dict[str, Any]:
    """One measurement in a fresh Python importing hocbf from ``src``."""
    cmd = _pinned([sys.executable, "-c", _CHILD, str(Path(__file__).resolve()), name], core)
    with tempfile.TemporaryDirectory() as cwd:  # nothing of this tree on sys.path
        try:
            out = subprocess.run(cmd, env=_env(src), cwd=cwd, capture_output=True, text=True,
                                 timeout=timeout)  # fmt: skip
        except subprocess.TimeoutExpired:
            return {"timeout_s": timeout}
    if out.returncode != 0:
        return {"error": out.stderr.strip()[-800:]}
    result = json.loads(out.stdout.strip().splitlines()[-1])
    if not Path(result["hocbf"]).resolve().is_relative_to(Path(src).resolve()):
        # an installed hocbf answered instead of the tree asked for
        return {"error": f"hocbf imported from {result['hocbf']}, not from {src}"}
    return result


def run_study(src: str, spec: Path, core: int | None, timeout: float) -> dict[str, Any]:
    """``hocbf study SPEC`` into a fresh database, one worker: wall and CPU time [s]."""
    with tempfile.TemporaryDirectory() as cwd:
        cmd = [sys.executable, "-m", "hocbf.cli", "study", str(spec), "--db",
               str(Path(cwd) / "study.sqlite"), "--workers", "1"]  # fmt: skip
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        try:
            out = subprocess.run(_pinned(cmd, core), env=_env(src), cwd=cwd,
                                 capture_output=True, text=True, timeout=timeout)  # fmt: skip
        except subprocess.TimeoutExpired:
            return {"timeout_s": timeout}
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        return {"error": out.stderr.strip()[-800:]}
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu}


def summarise(rounds: dict[str, dict[str, list[dict[str, Any]]]]) -> list[dict[str, Any]]:
    """Per row: the medians over rounds of both trees and their ratio this / reference."""
    table = []
    for name, (source, label, stat, unit) in ROWS.items():
        trees = rounds.get(source)
        if not trees:
            continue
        row: dict[str, Any] = {"row": name, "label": label, "unit": unit}
        for tree in TREES:
            values = [r[stat] for r in trees[tree] if stat in r]
            row[tree] = statistics.median(values) if values else None
            row[f"{tree}_rounds"] = values
        if row["this"] is not None and row["reference"]:
            row["ratio"] = row["this"] / row["reference"]
        table.append(row)
    return table


def markdown(table: list[dict[str, Any]]) -> str:
    lines = ["| measurement | this | reference | this / reference | rounds |",
             "|---|---:|---:|---:|---:|"]  # fmt: skip
    for r in table:
        ratio = f"{r['ratio']:.3f}" if "ratio" in r else "-"
        cells = [f"{r[t]:,.4g} {r['unit']}" if r[t] is not None else "-" for t in TREES]
        lines.append(f"| {r['label']} | {cells[0]} | {cells[1]} | {ratio} | "
                     f"{len(r['this_rounds'])} |")  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference", help="src/ of the tree to compare with")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--study-rounds", type=int, default=2, help="0: no study row")
    parser.add_argument("--study", type=Path, default=HERE / "studies" / "arm.toml")
    parser.add_argument("--only", nargs="+", choices=list(MEASURES), default=list(MEASURES))
    parser.add_argument("--core", type=int, default=1 if (os.cpu_count() or 1) > 1 else 0)
    parser.add_argument("--timeout", type=float, default=900.0)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--table-from", type=Path, help="print the table of a saved --json")
    args = parser.parse_args(argv)
    if args.table_from:
        print(markdown(summarise(json.loads(args.table_from.read_text())["rounds"])))
        return 0
    if args.reference is None:
        parser.error("--reference is required (except with --table-from)")
    trees = {"this": str(HERE / "src"), "reference": str(Path(args.reference).resolve())}
    rounds: dict[str, dict[str, list[dict[str, Any]]]] = {}
    loads = [os.getloadavg()]
    started = time.perf_counter()
    for r in range(max(args.rounds, args.study_rounds)):
        order = list(trees) if r % 2 == 0 else list(trees)[::-1]
        jobs = [n for n in args.only if r < args.rounds]
        jobs += ["study"] if r < args.study_rounds else []
        for name in jobs:
            for tree in order:
                if name == "study":
                    res = run_study(trees[tree], args.study, args.core, args.timeout)
                else:
                    res = run_measure(trees[tree], name, args.core, args.timeout)
                res["load_average"] = [round(v, 2) for v in os.getloadavg()]
                rounds.setdefault(name, {"this": [], "reference": []})[tree].append(res)
                print(f"round {r} {name} {tree}", json.dumps(res), flush=True)
        loads.append(os.getloadavg())
    table = summarise(rounds)
    print(markdown(table))
    if args.json:
        result = {
            "command": "python -m benchmarks.compare_trees " + " ".join(argv or sys.argv[1:]),
            "trees": trees,
            "core": args.core,
            "cpu_count": os.cpu_count(),
            "load_average_per_round": [[round(v, 2) for v in lv] for lv in loads],
            "total_s": time.perf_counter() - started,
            "table": table,
            "rounds": rounds,
        }
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
