"""The ``hocbf`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


def _paper_filter(scenario: str, method: str) -> Callable[[], Any]:
    def build() -> Any:
        from hocbf.paper.scenarios import get_scenario

        return get_scenario(scenario).safety_filter(method)

    return build


# ``hocbf export NAME``: the paper's filters (hocbf.export itself knows none)
PAPER_FILTERS: dict[str, Callable[[], Any]] = {
    "arm-qp55": _paper_filter("case1", "proposed"),  # QP (55): one obstacle
    "arm-qp13": _paper_filter("case1", "no_feasibility_constraint"),  # QP (13) on the arm
    "arm-qp60": _paper_filter("case2", "proposed"),  # QP (60): Type-2 over both obstacles
}


def _reproduce(args: argparse.Namespace) -> int:
    from hocbf.paper.reproduce import reproduce

    try:
        reproduce(args.out, args.only)
    except ValueError as err:
        print(f"hocbf reproduce: {err}", file=sys.stderr)
        return 2
    return 0


def _authority(args: argparse.Namespace) -> int:
    from hocbf.paper import authority, authority_report

    methods = dict(authority.METHODS)
    if args.methods:
        known = {m for ms in methods.values() for m in ms}
        bad = [m for m in args.methods if m not in known]
        if bad:
            print(f"hocbf stress: unknown method(s) {bad}; valid: {sorted(known)}", file=sys.stderr)
            return 2
        methods = {s: tuple(m for m in ms if m in args.methods) for s, ms in methods.items()}
    records, wall = authority.run_authority(workers=args.workers, methods=methods, db_dir=args.out)
    csv_path = authority_report.write_csv(records, args.out / "authority.csv")
    md = args.out / "authority_summary.md"
    md.write_text(authority_report.summary_markdown(records, wall))
    print(f"wrote {csv_path} and {md}", file=sys.stderr)
    return 0


def _league(args: argparse.Namespace) -> int:
    from hocbf.errors import HocbfError
    from hocbf.paper.league import league

    try:
        only = tuple(args.only.split(",")) if args.only else ()
        result = league(args.out, quick=args.quick, workers=args.workers, docs=args.docs, only=only)
    except (HocbfError, ValueError) as err:
        print(f"hocbf league: {err}", file=sys.stderr)
        return 2
    print(f"hocbf league: done in {result['wall_s'] / 60:.1f} min", file=sys.stderr)
    return 0


def _stress(args: argparse.Namespace) -> int:
    if args.sweep == "authority":
        return _authority(args)
    from hocbf.errors import HocbfError
    from hocbf.paper.figures.stress import STRESS_METRICS, plot_stress_map
    from hocbf.paper.stress import SWEEPS, get_sweep, run_sweep
    from hocbf.paper.stress_report import summary_markdown, write_csv
    from hocbf.plotting import save
    from hocbf.studies.backends import LocalBackend

    try:
        sweeps = list(SWEEPS) if args.sweep == "all" else [get_sweep(args.sweep).name]
        options = (args.grid, args.methods, args.workers, args.duration)
        # one pool for every sweep; each sweep's study database goes to --out (a re-run
        # with the same options resumes it)
        pool = LocalBackend(args.workers, persistent=True)
        try:
            results = [run_sweep(name, *options, db_dir=args.out, executor=pool) for name in sweeps]
        finally:
            pool.close()
    except (HocbfError, ValueError) as err:
        print(f"hocbf stress: {err}", file=sys.stderr)
        return 2
    text = ["# hocbf stress: summary", ""]
    for res in results:
        name = res.sweep.name
        written = [write_csv(res, args.out / f"stress_{name}.csv")]
        for metric in STRESS_METRICS:
            fig = plot_stress_map(res, metric)
            written.append(save(fig, args.out / f"stress_{name}_{metric}.png"))
        text.append(summary_markdown(res))
        print(f"wrote {', '.join(p.name for p in written)} to {args.out}", file=sys.stderr)
    (args.out / "stress_summary.md").write_text("\n".join(text))
    print(f"wrote {args.out / 'stress_summary.md'}", file=sys.stderr)
    return 0


def _study(args: argparse.Namespace) -> int:
    from hocbf.errors import HocbfError

    if (args.spec is None) == (args.summary is None):
        print("hocbf study: give a SPEC.toml to run, or --summary DB", file=sys.stderr)
        return 2
    for flag, value in (("--address", args.address), ("--min-cpus", args.min_cpus)):
        if value is not None and args.backend != "ray":
            print(f"hocbf study: {flag} is for the Ray backend; add --backend ray", file=sys.stderr)
            return 2
    try:
        if args.summary is not None:
            from hocbf.studies.summary import write_summary

            print(write_summary(args.summary, args.out), end="")
            return 0
        from hocbf.studies.registry import load_plugins
        from hocbf.studies.run import run_study
        from hocbf.studies.spec import load_spec

        plugins = tuple(args.plugin or ())
        load_plugins(plugins)  # before the spec: it may name a family they register
        spec = load_spec(args.spec)
        db = args.db if args.db is not None else Path(args.spec.stem + ".sqlite")
        result = run_study(
            spec,
            db,
            args.backend,
            args.workers,
            args.address,
            plugins=plugins,
            min_cpus=args.min_cpus,
        )
    except HocbfError as err:
        print(f"hocbf study: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "\nhocbf study: interrupted; rows written so far are kept, re-run to resume",
            file=sys.stderr,
        )
        return 130
    print(
        f"{db}: {result.skipped + result.written}/{result.total} rows; "
        f"summary: hocbf study --summary {db}"
    )
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


def _bench(args: argparse.Namespace) -> int:
    if args.plant == "mujoco":  # the robustness benchmark (docs/robustness.md)
        from hocbf.bench.robustness import main as robustness

        out = ["--out", str(args.out)] if args.out is not None else []
        return robustness(out + (["--quick"] if args.quick else []))
    from hocbf.bench import run_bench

    run_bench(quick=args.quick, json_path=args.json)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from hocbf import __version__

    parser = argparse.ArgumentParser(
        prog="hocbf",
        description="Safety filters with high-order control barrier functions.",
    )
    parser.add_argument("--version", action="version", version=f"hocbf {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser(
        "reproduce",
        help="run the seed paper's experiments; write figures, summary.json and summary.md",
    )
    rep.add_argument("--out", type=Path, default=Path("reproduce-out"), help="output folder")
    rep.add_argument(
        "--only",
        action="append",
        metavar="NAME",
        help="run only this scenario (repeatable); default: all",
    )
    rep.set_defaults(func=_reproduce)
    st = sub.add_parser(
        "stress",
        help="2-D stress sweeps of the arm: heat maps of infeasible QPs and min b per method",
    )
    st.add_argument("--out", type=Path, default=Path("stress-out"), help="output folder")
    st.add_argument(
        "--sweep",
        default="all",
        metavar="NAME",
        help="speed_bound, obstacle, all (default: both) or authority (the bounds bind: "
        "authority ratio x kinetic energy x dt on the arm and the point mass, every method)",
    )
    st.add_argument("--grid", type=int, default=5, help="points per axis (default 5)")
    st.add_argument(
        "--methods", nargs="+", metavar="M", help="methods to run (default: every method)"
    )
    st.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: every core)"
    )
    st.add_argument(
        "--duration", type=float, default=None, help="horizon [s] (default: the sweep's, 2.5)"
    )
    st.set_defaults(func=_stress)
    study = sub.add_parser(
        "study",
        help="run (or resume) a Monte-Carlo study from a TOML spec, or summarise its database",
        description="Run the rollouts of SPEC.toml into an SQLite database, skipping those "
        "already there (re-run the same command to resume), or with --summary print and "
        "write the per-method tables and plots of a study database.",
    )
    study.add_argument("spec", nargs="?", type=Path, help="study spec (TOML; see docs/studies.md)")
    study.add_argument("--db", type=Path, help="database (default: ./<spec name>.sqlite)")
    study.add_argument("--backend", choices=("local", "ray"), default="local")
    study.add_argument(
        "--workers", type=_positive_int, help="local worker processes (default: all cores)"
    )
    study.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    study.add_argument(
        "--plugin",
        action="append",
        metavar="MODULE",
        help="import this module first: it registers study families (repeatable; every "
        "worker imports it too)",
    )
    study.add_argument(
        "--min-cpus",
        type=_positive_int,
        metavar="N",
        help="Ray: wait up to 60 s for the cluster to offer N CPUs (nodes that join late)",
    )
    study.add_argument("--summary", type=Path, metavar="DB", help="summarise this database")
    study.add_argument("--out", type=Path, help="summary folder (default: <DB>-summary)")
    study.set_defaults(func=_study)
    bench = sub.add_parser(
        "bench",
        help="time every filter per step against cvxpy and quadprog references, in one run",
    )
    bench.add_argument("--json", type=Path, metavar="FILE", help="also write the results here")
    bench.add_argument(
        "--quick", action="store_true", help="small samples, no reproduce (rough numbers)"
    )
    bench.add_argument(
        "--plant",
        choices=("model", "mujoco"),
        default="model",
        help="mujoco: the robustness benchmark instead (MuJoCo plants, model error, "
        "robust terms; needs hocbf[mujoco,urdf]; writes JSON, CSV, tables and plots to --out)",
    )
    bench.add_argument(
        "--out", type=Path, help="folder of --plant mujoco's files (default robustness-out)"
    )
    bench.set_defaults(func=_bench)
    lg = sub.add_parser(
        "league",
        help="every method on the same starts of six benchmarks and an authority sweep "
        "(docs/league.md)",
    )
    lg.add_argument("--out", type=Path, default=Path("out/league"), help="databases, specs, json")
    lg.add_argument("--docs", type=Path, help="where league.md and img/ go (default: --out)")
    lg.add_argument("--quick", action="store_true", help="2 starts per benchmark (a check)")
    lg.add_argument("--workers", type=_positive_int, help="local processes (default: all cores)")
    lg.add_argument("--only", metavar="NAMES", help="comma-separated benchmarks (e.g. arm,acc)")
    lg.set_defaults(func=_league)
    from hocbf.export.command import add_parser as add_export

    add_export(sub, PAPER_FILTERS)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
