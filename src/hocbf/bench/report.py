"""Plain-text report of a :func:`hocbf.bench.run_bench` result."""

from __future__ import annotations

from typing import Any, TextIO


def _num(value: Any, fmt: str = "{:.1f}") -> str:
    return "-" if value is None else fmt.format(value)


def _us(ns: Any) -> Any:
    return None if ns is None else ns / 1e3


def _code_kb(ex: dict[str, Any]) -> str:
    size = ex.get("code_bytes")
    return "code size -" if size is None else f"generated code {size / 1e3:.0f} kB"


def print_report(result: dict[str, Any], out: TextIO) -> None:
    m = result["machine"]
    w = out.write
    w(f"machine: {m['cpu']}, {m['cores']} cores, load {m['load_average']}, {m['platform']}\n")
    w(
        f"python {m['python']}, casadi {m['casadi']}, daqp {m['daqp']} (direct call: "
        f"{m['daqp_direct_call']}), numpy {m['numpy']}, cvxpy {m['cvxpy']}, "
        f"quadprog {m['quadprog']}, C compiler: {m['c_compiler']}\n"
    )
    w(
        f"command: {result['command']}  ({result['samples_per_case']} states per case, "
        f"{result['rounds']} interleaved rounds)\n\n"
    )
    header = f"{'problem':28s} {'filter':14s} {'implementation':20s} "
    header += f"{'median us':>10s} {'p99 us':>9s} {'x hocbf':>8s} {'max|du|':>9s}\n"
    w(header)
    w("-" * (len(header) - 1) + "\n")
    for r in result["cases"]:
        w(
            f"{r['problem']:28s} {r['filter']:14s} {r['implementation']:20s} "
            f"{r['median_us']:10.1f} {r['p99_us']:9.1f} {_num(r.get('ratio'), '{:.2f}'):>8s} "
            f"{_num(r.get('max_abs_du'), '{:.1e}'):>9s}\n"
        )
    for s in result["skipped"]:
        w(f"skipped: {s['case']} ({s['reason']})\n")
    w("\ntargets:\n")
    for t in result["targets"]:
        w(f"  {target_line(t)}\n")
    ex = result.get("export")
    if ex:
        if "error" in ex:
            w(f"\nexported C ({ex['problem']}): FAILED ({ex['error']})\n")
        else:
            w(
                f"\nexported C ({ex['problem']}, QP 55): median "
                f"{ex['export_median_ns'] / 1e3:.2f} us, "
                f"p99 {ex['export_p99_ns'] / 1e3:.2f} us; Python flt.solve on the same states "
                f"median {_num(_us(ex.get('python_median_ns')), '{:.2f}')} us; "
                f"{_code_kb(ex)}\n"
            )
    for r in result.get("robots", []):
        if "error" in r:
            w(f"robot {r['robot']}: skipped ({r['error']})\n")
            continue
        verdict = "met" if r["met"] else "MISSED"
        w(
            f"robot {r['robot']} {r['filter']}: median {r['median_us']:.1f} us (target "
            f"{r['target_us']:.0f}), p99 {r['p99_us']:.1f} us, build {r['build_s']:.2f} s, "
            f"compile {r['compile_s']:.1f} s, {r['instructions']} SX instructions: {verdict}\n"
            f"  {r['daqp_ratio']:.2f}x daqp.solve ({r['daqp_median_us']:.1f} us) on the same QPs"
        )
        if "daqp_ratio_target" in r:
            ok = "met" if r["daqp_ratio_met"] else "MISSED"
            w(f" (target {r['daqp_ratio_target']}x: {ok})")
        ex = r.get("export")
        if ex is not None and "error" in ex:
            w(f"; exported C: FAILED ({ex['error']})")
        elif ex is not None:
            ok = "met" if ex["met"] else "MISSED"
            w(f"; exported C median {ex['export_median_ns'] / 1e3:.2f} us (target "
              f"{ex['target_ns'] / 1e3:.0f} us: {ok})")  # fmt: skip
        w("\n")
    w("\nclosed loop (arm, case 1):\n")
    for r in result["rollout"]:
        extra = f", filter median {r['filter_median_us']:.1f} us" if "filter_median_us" in r else ""
        if r.get("first_call_s"):
            first = r["first_call_s"]
            extra += f" (loop reused; the first call, which builds it, took {first:.2f} s)"
        w(f"  {r['rollout']} {r['method']}: {r['per_step_us']:.1f} us per step{extra}\n")
    if "rollout_cost" in result:
        from hocbf.bench.rollout_cost import report  # (see run_bench)

        w(report(result["rollout_cost"]))
    rep = result["reproduce"]
    if "total_s" in rep:
        status = "ok" if rep["returncode"] == 0 else f"FAILED: {rep.get('error')}"
        w(f"hocbf reproduce: {rep['total_s']:.1f} s ({status})\n")
    else:
        w(f"hocbf reproduce: skipped ({rep['skipped']})\n")
    mem = result["memory"]
    if "error" in mem:
        w(f"rollout memory: FAILED ({mem['error']})\n")
    else:
        w(
            f"rollout memory ({mem['horizon_s']:.0f} s horizon, {mem['steps']} steps, "
            f"{mem['rollout']}): peak RSS {mem['peak_rss_mb']:.0f} MB (after setup "
            f"{mem['baseline_rss_mb']:.0f} MB), trajectory arrays {mem['trajectory_mb']:.1f} MB, "
            f"{mem['per_step_us']:.1f} us per step (run alongside: {mem['concurrent_with']})\n"
        )
    w("\nscaling with the number of HOCBF rows (double integrator, QP 13):\n")
    w(f"  {'rows':>5s} {'median us':>10s} {'p99 us':>9s} {'general us':>11s} {'build s':>8s}\n")
    for r in result["scaling"]["rows"]:
        w(
            f"  {r['rows']:5d} {r['median_us']:10.1f} {r['p99_us']:9.1f} "
            f"{r['general_median_us']:11.1f} {r['build_s']:8.2f}\n"
        )
    w("scaling with the number of barriers (discs on a ring; cold start, side by side):\n")
    w(f"  {'filter':12s} {'N':>4s} {'instr':>6s} {'build cpu s':>11s} {'compile cpu s':>13s} "
      f"{'median us':>10s} {'daqp us':>8s} {'ratio':>6s}\n")  # fmt: skip
    for r in result["scaling"].get("barriers", []):
        w(
            f"  {r['filter']:12s} {r['barriers']:4d} {r['instructions']:6d} "
            f"{r.get('build_cpu_s', float('nan')):11.2f} {r['compile_cpu_s']:13.2f} "
            f"{r['median_us']:10.1f} {r['daqp_median_us']:8.1f} {r['ratio']:6.2f}\n"
        )
    for kind, slopes in result["scaling"].get("barrier_slopes", {}).items():
        w(f"  {kind}: log-log slope against N (1 = linear): "
          + ", ".join(f"{k} {v:.2f}" for k, v in slopes.items()) + "\n")  # fmt: skip
    w("scaling with the horizon (dt = 1 ms; after a warm-up run that builds the loop):\n")
    w(
        f"  {'loop':15s} {'problem':26s} {'horizon s':>9s} {'steps':>7s} {'wall s':>7s} "
        f"{'us/step':>8s} {'traj MB':>8s}\n"
    )
    for r in result["scaling"]["horizon"]:
        w(
            f"  {r['loop']:15s} {r['problem']:26s} {r['duration_s']:9.1f} {r['steps']:7d} "
            f"{r['wall_s']:7.2f} {r['per_step_us']:8.1f} {r['trajectory_mb']:8.2f}\n"
        )
    w(f"\ntotal: {result['total_s']:.0f} s\n")


def target_line(t: dict[str, Any]) -> str:
    """One target as a line: a time per step in us (``value_us``) or a compile time in s
    (``value_s``), its limit and whether it was met."""
    unit = "us" if "value_us" in t else "s"
    value, limit = t[f"value_{unit}"], t[f"limit_{unit}"]
    verdict = "met" if t["met"] else f"MISSED by {value - limit:.1f} {unit}"
    what = f"{t['case']}: {t['statistic']} = {value:.1f} {unit}"
    return f"{what} (target < {limit:.1f} {unit}): {verdict}"
