"""The league's page: docs/league.md (tables, commands, seeds), its plots and league.json."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

from hocbf.paper import league_methods as lm
from hocbf.studies.league import Benchmark, Cell

HEADER = (
    "| method | feasible (Wilson 95 %) | safe: min b >= 0 at and between samples (Wilson 95 %) "
    "| min b | mean abs(u - u_nom) | largest input jump | step p50 / p99 [us] "
    "| x0 in own certified set: feasible, safe | outside it: feasible, safe | engine |\n"
    "|---|---|---|---|---|---|---|---|---|---|"
)


def _g(v: float) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3g}"


def _split(split) -> str:
    if split is None:
        return "no certified set"
    f, s = split
    if not f.n:
        return "0 starts"
    return f"{f.k}/{f.n}, {s.k}/{s.n}"


def cell_row(c: Cell) -> str:
    feasible = "no QP" if c.method == "unfiltered" else str(c.feasible)
    return (
        f"| {lm.LABELS.get(c.method, c.method)} | {feasible} | {c.safe} "
        f"| {_g(c.min_b)} | {_g(c.intervention)} | {_g(c.u_jump_max)} "
        f"| {_g(c.step_p50_us)} / {_g(c.step_p99_us)} | {_split(c.inside)} "
        f"| {_split(c.outside)} | {c.engine} |"
    )


def table(bench: Benchmark, cells: Sequence[Cell]) -> str:
    lines = [HEADER, *(cell_row(c) for c in cells)]
    for method, why in bench.not_applicable.items():
        lines.append(f"| {lm.LABELS.get(method, method)} | n/a: {why} |" + " |" * 8)
    errors = {c.method: c.errors for c in cells if c.errors}
    if errors:
        lines += [
            "",
            f"Error rows (not in the rates; see the database's `error` column): {errors}.",
        ]
    return "\n".join(lines)


def plot_rates(bench: Benchmark, cells: Sequence[Cell], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.2))
    for j, (key, colour) in enumerate((("feasible", "tab:blue"), ("safe", "tab:green"))):
        for i, c in enumerate(cells):
            rate = getattr(c, key)
            if not rate.n or (key == "feasible" and c.method == "unfiltered"):
                continue
            p, (lo, hi) = rate.k / rate.n, rate.interval
            ax.errorbar(i + 0.18 * (2 * j - 1), p, yerr=[[p - lo], [hi - p]], fmt="o",
                        color=colour, label=key if i == 0 else None)  # fmt: skip
    ax.set_xticks(range(len(cells)), [c.method for c in cells], rotation=35, ha="right")
    ax.set(ylim=(-0.05, 1.05), ylabel="rate", title=bench.title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_authority(tables: dict[str, list[Cell]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted((k for k in tables if k.startswith("authority_")),
                   key=lambda k: float(k.split("_")[1]))  # fmt: skip
    if not names:
        return
    ratios = [float(k.split("_")[1]) for k in names]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5), sharey=True)
    for c0 in tables[names[0]]:
        m = c0.method
        cells = [next(c for c in tables[k] if c.method == m) for k in names]
        for ax, key in zip(axes, ("feasible", "safe"), strict=True):
            if key == "feasible" and m == "unfiltered":
                continue
            ax.plot(ratios, [getattr(c, key).k / max(getattr(c, key).n, 1) for c in cells],
                    "o-", label=m, lw=1)  # fmt: skip
    for ax, key in zip(axes, ("feasible", "safe"), strict=True):
        ax.set(xscale="log", xlabel="u_max / u_req", title=f"{key} rate", ylim=(-0.05, 1.05))
    axes[1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


NOTES = """## What runs, and the choices made

- **Same loop per benchmark.** Every method of a benchmark runs on the same starts (the
  spec's inputs), with the benchmark's nominal controller, dt, RK4 and DAQP; the engine is
  `auto` (the compiled loop where the method and controller compile, `simulate` where the
  nominal is Python: the unicycle and the Panda). Columns: *feasible* = no certified-
  infeasible QP in the run; *safe* = min b >= 0 at every sample and at 1/4, 1/2, 3/4 of
  every step; *min b* over all starts; *mean abs(u - u_nom)* the mean over starts of the
  run's mean 2-norm; *largest input jump* max over starts of max_k inf-norm(u_{k+1} - u_k);
  *step p50 / p99* the median over starts of the per-step time's median, and the largest
  per-start 99th percentile (`info["solve_s"]`: under the compiled loop a chunk's wall
  time per step, controller, filter and RK4 together; under `simulate` one filter call).
  Times are from a shared 2-core machine: compare within one table only.
- **Arm** (`league_arm`): `studies/arm.toml` and `studies/arm_slow_start.toml` (their
  first n rollouts: same seeds, same inputs), one obstacle. The paper's methods, slack,
  optimal decay and QP (13) share one filter per method on runtime parameters (C); the
  three competing filters are built per rollout on the obstacle as constants (CasADi's VM).
  BrakingCBF: a_max = 0.5 u_max sum_j |L_g L_f b(q0, 0)|_j (half the braking capacity at
  rest at the start; not a bound proven over the run: `braking_margin` says where it
  fails). PACBF: alpha_1 = k1 s scaled by p_1 (p_1(0) = 1 in [0, 3], pulled back to 1 by
  a relaxed CLF of rate 1/s), alpha_2 = k2 s scaled by p_2 around 1. BackupCBF: u_b =
  sat(-5 qd), S_B = {b(q) >= 0.1 |qd|^2} (not proven invariant), T = 1 s, 5 samples,
  2 RK4 steps between, decay variable (weight 2); 5 samples keep its per-step cost
  (the arm's flow and Jacobian unrolled) inside the league's time.
- **Point mass** (`league_point_mass`): one disc (the default first disc of
  `point_mass.EXAMPLE`), |u_i| <= 1 N, random start as `studies/point_mass_batch.toml`.
  BrakingCBF a_max = 2 u_max r (b'' = 2|v|^2 + 2 (p - c).u >= 2 u_max |p - c|_1 >= 2 u_max r
  outside the disc: proven, conservative). Backup: u_b = sat(-2 v), S_B = {b >= |v|^2},
  T = 3 s, 15 samples.
- **ACC** (`league_acc`, `hocbf.models.acc`: the public PACBF code's constants): nominal
  u = F_r(v)/M + 0.5 (v_des - v), saturated to [-0.2 g, 0.4 g], the same for every method
  (the example's speed CLF is left out so that all methods share it); HOCBF gains
  alpha_1 = 0.103 s^2, alpha_2 = s (the code's QP with p_1, p_2 frozen). BrakingCBF
  a_max = 0.2 g (gap'' = F_r/M - u >= 0.2 g under the least braking bound: proven).
  PACBF: the code's gains and weights (p_1(0) = 0.103, p_1 CLF rate 10, weights 2e12).
  Backup: full braking at 0.2 g, S_B = {v <= v_lead and gap >= 10 m} (invariant under
  it), T = 8 s, 16 samples.
- **Unicycle** (`league_unicycle`): `studies/unicycle.toml`'s inputs, the two discs of
  `examples/unicycle_family.py`. Backup: brake along the heading (a = sat(-2 v), no turn),
  S_B = {min b_i >= v^2}, T = 3 s, 15 samples.
- **Panda** (`league_panda`): `examples/05_urdf_arm.py`'s arm, sphere, PD with gravity
  compensation and 40 % torque limits; the paper's QP (55) with the closed-form energy
  barrier (alpha_e = 20 J/m^2); the filters are built once per process.
- **Authority sweep** (`league_arm_authority`): the arm.toml distribution of obstacles and
  speeds; the bound u_max = ratio x u_req with u_req = M_11(q0) qd0_1^2 / (2 dtheta), the
  joint-1 torque that stops the rigidly turning arm before its end effector reaches the
  obstacle (dtheta: the first contact of the rigid sweep; `hocbf.paper.league_authority`,
  checked against the circle-disc closed form in tests/paper/test_league.py). A start
  whose rigid sweep misses the obstacle has no requirement: an error row, counted in the
  table's `rows`, not in its rates.
"""


def write_page(
    benches: Sequence[Benchmark], tables: dict[str, list[Cell]], wall_s: float, docs: Path,
    quick: bool, out: Path,
) -> Path:  # fmt: skip
    """Write ``docs/league.md``, ``docs/img/league_*.png`` and ``out/league.json``."""
    docs = Path(docs)
    img = docs / "img"
    img.mkdir(parents=True, exist_ok=True)
    suffix = "-quick" if quick else ""
    parts = [
        "# The league: every method on the same starts" + (" (quick run)" if quick else ""),
        "",
        "Generated by `hocbf league --out OUT" + (" --quick" if quick else "") + "`"
        f" in {wall_s / 60:.1f} min (wall time of the run that wrote the rows, 2 shared cores);"
        " do not edit by hand: the",
        "text around the tables is in `src/hocbf/paper/league_report.py`.",
        "",
        "Every cell is one (benchmark, method) of one study database. To recompute a cell's rows:",
        "`hocbf study OUT/specs/<benchmark>.toml --plugin hocbf.paper.league_authority "
        "--db OUT/<benchmark>.sqlite`; rollout i of a spec with seed s draws its inputs from",
        "`numpy.random.default_rng(numpy.random.SeedSequence(s, spawn_key=(i,)))`"
        " (docs/studies.md),",
        "and every method of a benchmark runs on those same inputs.",
        "",
    ]
    for bench in benches:
        cells = tables[bench.name]
        spec = bench.spec_data(quick)
        png = img / f"league_{bench.name}.png"
        if not bench.name.startswith("authority_"):
            plot_rates(bench, cells, png)
        parts += [
            f"## {bench.title}",
            "",
            f"Family `{spec['family']}`, seed {spec['seed']}, {spec['n_rollouts']} starts; "
            f"spec `OUT/specs/{bench.name}{suffix}.toml`, command "
            f"`hocbf study OUT/specs/{bench.name}{suffix}.toml --plugin "
            f"hocbf.paper.league_authority --db OUT/{bench.name}{suffix}.sqlite`.",
            "",
            table(bench, cells),
            "",
        ]
        if png.exists() and not bench.name.startswith("authority_"):
            parts += [f"![{bench.name}](img/{png.name})", ""]
    plot_authority(tables, img / "league_authority.png")
    if (img / "league_authority.png").exists():
        parts += ["## Authority sweep", "", "![authority](img/league_authority.png)", ""]
    parts += [NOTES, "## Certified sets", "", "| method | x0 counts as inside when |", "|---|---|"]
    parts += [f"| {lm.LABELS[m]} | {lm.CERTIFIED_SET[m]} |" for m in lm.LEAGUE_METHODS]
    page = docs / ("league.md" if not quick else "league-quick.md")
    page.write_text("\n".join(parts) + "\n")
    payload = {
        "wall_s": wall_s,
        "quick": quick,
        "benchmarks": {
            b.name: {
                "spec": b.spec_data(quick),
                "not_applicable": b.not_applicable,
                "cells": [c.as_dict() for c in tables[b.name]],
            }
            for b in benches
        },
    }
    (Path(out) / f"league{suffix}.json").write_text(json.dumps(payload, indent=1))
    return page
