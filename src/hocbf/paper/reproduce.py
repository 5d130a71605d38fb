"""`hocbf reproduce`: the seed paper's experiments, figures and tables, with our baselines."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from hocbf.paper import figures as paper_figures
from hocbf.paper.scenarios import BOUND_STUDY, SCENARIOS, RunResult, get_scenario, run
from hocbf.paper.scenarios.arm import BASELINE_METHODS, METHODS, VARIANT_METHODS
from hocbf.paper.scenarios.report import comparison_with_paper, summary_markdown
from hocbf.plotting import save as save_figure

FIGURE_METHODS = ("proposed", "no_feasibility_constraint", "unfiltered")
# The ablation baselines and the issue-14 variants run only here, to keep `hocbf
# reproduce` near a minute.
BASELINE_SCENARIOS = ("case1", "case2", "stress_moving_start", "stress_moving_start_ae5")
# b(t) of these is drawn in barriers_baselines_<scenario>.png for one-obstacle scenarios.
BASELINE_FIGURE_METHODS = ("proposed", "no_feasibility_constraint", *BASELINE_METHODS)


def reproduce(
    out: Path, only: Sequence[str] | None = None, stream: TextIO = sys.stderr
) -> dict[str, dict[str, dict[str, Any]]]:
    """Run every scenario (or those in ``only``) with every method; write figures and tables.

    Returns the summary written to ``out/summary.json``: scenario -> method -> metrics.
    """
    names = list(only) if only else list(SCENARIOS)
    for name in names:
        get_scenario(name)  # fail early on a bad name, listing the valid ones
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(name, method) for name in names for method in scenario_methods(name)]
    results: dict[str, dict[str, RunResult]] = {}
    started = time.perf_counter()
    for i, (name, method) in enumerate(jobs, 1):
        label = f"[{i}/{len(jobs)}] {name} / {method}"
        res = run(get_scenario(name), method, _progress(label, stream))
        results.setdefault(name, {})[method] = res
        m = res.metrics
        stream.write(
            f"\r{label}: min b = {[round(v, 5) for v in m['min_b']]}, "
            f"infeasible QPs = {m['infeasible_qps']}, {m['wall_s']:.1f} s\n"
        )
    summary = {n: {m: r.metrics for m, r in runs.items()} for n, runs in results.items()}
    total = time.perf_counter() - started
    _write_figures(results, out, stream)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    text = summary_markdown(summary, total) + "\n" + comparison_with_paper(summary)
    (out / "summary.md").write_text(text)
    stream.write(f"wrote {out / 'summary.json'} and {out / 'summary.md'} ({total:.0f} s)\n")
    return summary


def scenario_methods(name: str) -> tuple[str, ...]:
    """The methods `hocbf reproduce` runs on scenario ``name``."""
    if name in BASELINE_SCENARIOS:
        return METHODS
    extra = (*BASELINE_METHODS, *VARIANT_METHODS)
    return tuple(m for m in METHODS if m not in extra)


def _progress(label: str, stream: TextIO):
    def report(step: int, n_steps: int) -> None:
        if stream.isatty():
            stream.write(f"\r{label}: {100 * step // n_steps:3d} %")
            stream.flush()

    return report


def _write_figures(results: dict[str, dict[str, RunResult]], out: Path, stream: TextIO) -> None:
    figures: list[Path] = []

    def save(fig, name: str) -> None:
        path = out / name
        save_figure(fig, path)
        figures.append(path)

    for name, runs in results.items():
        shown = [runs[m] for m in FIGURE_METHODS if m in runs]
        save(paper_figures.plot_paths(shown), f"paths_{name}.png")
        save(paper_figures.plot_barriers([runs["proposed"]]), f"barriers_{name}.png")
        baseline = runs["no_feasibility_constraint"]
        save(paper_figures.plot_inputs_comparison(runs["proposed"], baseline), f"inputs_{name}.png")
        save(paper_figures.plot_gain(runs["proposed"]), f"gain_{name}.png")
        compared = [runs[m] for m in BASELINE_FIGURE_METHODS if m in runs]
        if len(compared) == len(BASELINE_FIGURE_METHODS) and len(compared[0].obstacles) == 1:
            save(paper_figures.plot_barriers(compared), f"barriers_baselines_{name}.png")
    study = [results[n]["proposed"] for n in BOUND_STUDY if n in results]
    if len(study) == len(BOUND_STUDY):
        save(paper_figures.plot_bound_study(study), "bound_study.png")
    for name in ("case1", "case2"):
        if name in results:
            gif = paper_figures.animate_arm(
                results[name]["proposed"],
                out / f"arm_{name}.gif",
                ghost=results[name]["unfiltered"],
            )
            figures.append(gif)
    stream.write(f"wrote {len(figures)} figures to {out}\n")
