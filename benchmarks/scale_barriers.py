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
        sys.path.insert(0, here)
        from hocbf.bench.scale import plot_scale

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


if __name__ == "__main__":
    raise SystemExit(main())
