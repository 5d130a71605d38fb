"""Figures of a study: rates per method with their intervals, and the spread of min b."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib.pyplot as plt
import numpy as np

from hocbf.plotting.style import method_style, save

if TYPE_CHECKING:  # types only: summary calls these plots, so no import back at run time
    from hocbf.studies.summary import MethodSummary, Rate


def plot_rates(summaries: Sequence[MethodSummary], path: Path) -> Path:
    """Feasibility and safety-violation rates per method, Wilson 95 % intervals as bars."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    panels = (
        ("feasible", "rollouts with every QP feasible"),
        ("unsafe", "rollouts with min b < 0"),
    )
    for ax, (attr, title) in zip(axes, panels, strict=True):
        for i, s in enumerate(summaries):
            rate: Rate | None = getattr(s, attr)
            if rate is None:
                ax.text(i, 0.02, "no QP", ha="center", va="bottom", fontsize=8)
                continue
            lo, hi = rate.interval
            ax.bar(i, rate.value, color=method_style(s.method).color, alpha=0.85)
            ax.errorbar(
                i,
                rate.value,
                yerr=[[max(0.0, rate.value - lo)], [max(0.0, hi - rate.value)]],
                color="black",
                capsize=4,
            )
        ax.set_xticks(range(len(summaries)), [s.method for s in summaries], rotation=20, ha="right")
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("fraction of rollouts")
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3)
    return save(fig, path)


def plot_min_b(rows: Sequence[dict[str, Any]], methods: Sequence[str], path: Path) -> Path:
    """Histogram of each rollout's min b per method; b < 0 (left of the line) is unsafe."""
    fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
    values = {
        m: np.array([r["min_b"] for r in rows if r["method"] == m and r["status"] == "ok"])
        for m in methods
    }
    values = {m: v for m, v in values.items() if v.size}
    if values:
        every = np.concatenate(list(values.values()))
        bins = np.histogram_bin_edges(every, bins=min(60, max(10, every.size // 10))).tolist()
        for method, v in values.items():
            style = method_style(method)
            ax.hist(v, bins=bins, histtype="step", linewidth=1.8, color=style.color, label=method)
    ax.axvline(0.0, color="black", linestyle="--", linewidth=1)
    ax.set_xlabel("min b over the rollout (family units, e.g. m^2)")
    ax.set_ylabel("rollouts")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return save(fig, path)
