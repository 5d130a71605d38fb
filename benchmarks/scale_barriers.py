"""`hocbf bench`'s many-barrier rows (:mod:`hocbf.bench.scale`) for this tree and, side by
side, for another source tree (the step before a change), and the scaling figure.

    python -m benchmarks.scale_barriers [--counts 4 8 16 32 64 128 256] [--samples 500]
        [--reference OLD_SRC] [--core 1] [--json out.json] [--figure docs/img/scale_barriers.png]

Every row runs in its own Python (pinned to ``--core`` where taskset exists), this tree's
and the reference's alternating per (N, filter), so both see the same machine load; both
are measured by this tree's ``scale_row`` (the reference's hocbf imported). A row that
does not finish in ``--timeout`` seconds is recorded as such.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

# This tree's row code (loaded by path) on the hocbf of PYTHONPATH: one measurement for both.
_ROW = """
import importlib.util, json, sys
spec = importlib.util.spec_from_file_location("scale_here", sys.argv[4])
scale = importlib.util.module_from_spec(spec)
spec.loader.exec_module(scale)
print(json.dumps(scale.scale_row(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))))
"""


def run_row(src: str, kind: str, n: int, samples: int, core: int | None, timeout: float) -> Any:
    """One row of ``hocbf.bench.scale`` in a Python importing hocbf from ``src``."""
    env = dict(os.environ, PYTHONPATH=src, MPLBACKEND="Agg")
    here = Path(__file__).resolve().parents[1] / "src" / "hocbf" / "bench" / "scale.py"
    cmd = [sys.executable, "-c", _ROW, kind, str(n), str(samples), str(here)]
    if core is not None and shutil.which("taskset"):
        cmd = ["taskset", "-c", str(core), *cmd]
    try:
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"filter": kind, "barriers": n, "timeout_s": timeout}
    if out.returncode != 0:
        return {"filter": kind, "barriers": n, "error": out.stderr.strip()[-500:]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[4, 8, 16, 32, 64, 128, 256])
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--reference", help="src/ of the tree to compare with")
    parser.add_argument("--reference-label", default="before")
    parser.add_argument("--core", type=int, default=None)
    parser.add_argument("--timeout", type=float, default=600.0)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--figure", type=Path)
    args = parser.parse_args(argv)
    here = str(Path(__file__).resolve().parents[1] / "src")
    rows: dict[str, list[Any]] = {"this": [], "reference": []}
    for n in args.counts:
        for kind in ("plain", "feasibility"):
            trees = [("this", here)] + ([("reference", args.reference)] if args.reference else [])
            for label, src in trees:
                row = run_row(src, kind, n, args.samples, args.core, args.timeout)
                rows[label].append(row)
                print(label, json.dumps(row), flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    if args.figure:
        main_pts: dict[str, Any] = {}
        for r in rows["reference"]:
            if "median_us" in r:
                pts = main_pts.setdefault(r["filter"], {"instructions": [], "compile": [],
                                                        "step": []})  # fmt: skip
                pts["instructions"].append((r["barriers"], r["instructions"]))
                pts["compile"].append((r["barriers"], r["build_cpu_s"] + r["compile_cpu_s"]))
                pts["step"].append((r["barriers"], r["median_us"]))
        this = [r for r in rows["this"] if "median_us" in r]
        plot_scale(this, str(args.figure), main_pts, args.reference_label)
    return 0


def plot_scale(
    rows: list[dict[str, Any]], path: str, main: dict[str, Any] | None = None,
    main_label: str = "before",
) -> None:  # fmt: skip
    """SX instructions, step time (with daqp.solve alone) and cold start (build + compile
    CPU) against N, both filters (log-log). ``main``: optional {filter: {"instructions":
    [(N, count)], "compile": [(N, s)], "step": [(N, us)]}} of another step to compare,
    labelled ``main_label``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12.0, 3.6))
    panels = (("instructions", "instructions", "SX instructions"),
              ("median_us", "step", "flt.solve median [us]"),
              ("cold_cpu_s", "compile", "cold start: build + compile [CPU s]"))  # fmt: skip
    for kind, color in (("plain", "C0"), ("feasibility", "C1")):
        own = sorted((r["barriers"], r) for r in rows if r["filter"] == kind)
        n = [b for b, _ in own]
        label = "QP (13)" if kind == "plain" else "QP (20)"
        for ax, (key, main_key, _) in zip(axes, panels, strict=True):
            ax.loglog(n, [r[key] for _, r in own], "o-", color=color, label=label)
            pts = (main or {}).get(kind, {}).get(main_key)
            if pts:
                m = np.array(pts, dtype=float)
                ax.loglog(m[:, 0], m[:, 1], "s--", color=color, alpha=0.5,
                          label=f"{label}, {main_label}")  # fmt: skip
        axes[1].loglog(n, [r["daqp_median_us"] for _, r in own], "x:", color=color,
                       label=f"{label}: daqp.solve alone")  # fmt: skip
    for ax, (_, _, what) in zip(axes, panels, strict=True):
        ax.set_xlabel("discs N")
        ax.set_ylabel(what)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
