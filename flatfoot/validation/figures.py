"""Figures of the validation chapter: the sensitivity study's tornado plot and the mesh-convergence curves."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from flatfoot.io import atomic  # noqa: E402

LABELS = {"peak_pressure_kPa": "peak nodal pressure", "sensor_peak_pressure_kPa": "peak sensor pressure",
          "contact_area_cm2": "contact area", "rearfoot_share_pct": "rearfoot share",
          "midfoot_share_pct": "midfoot share", "forefoot_share_pct": "forefoot share", "toes_share_pct": "toes share",
          "arch_index": "arch index"}


def tornado(change: pd.DataFrame, metrics: tuple[str, ...], path: str | Path, title: str | None = None) -> Path:
    """One panel per metric: each run a bar from 0 to its change (% of the base run), a factor's first setting
    orange, its second blue, a single alternative grey; factors sorted by their largest effect on the first
    metric, each bar labelled with its setting, a factor that changes nothing labelled once."""
    runs = change[change.factor != "base"]
    order = runs.groupby("factor")[metrics[0]].apply(lambda x: x.abs().max()).sort_values().index
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.3 * len(metrics), 0.42 * len(order) + 1.5), dpi=130,
                             sharey=True)
    axes = np.atleast_1d(axes)
    for ax, m in zip(axes, metrics):
        span = max(1.0, float(np.nanmax(np.abs(runs[m].to_numpy(float)))))
        for y, f in enumerate(order):
            r = runs[runs.factor == f]
            if (r[m].abs() < 0.005 * span).all():
                ax.annotate(f"{', '.join(r.setting)}: < {0.005 * span:.2g} %", (0, y), fontsize=6, va="center",
                            xytext=(3, 0), textcoords="offset points", color="0.35")
                continue
            colours = ["tab:grey"] if len(r) == 1 else ["tab:orange", "tab:blue"] + ["tab:green"] * (len(r) - 2)
            for (_, row), c in zip(r.iterrows(), colours):
                ax.barh(y, row[m], color=c, alpha=0.8, height=0.6)
                ax.annotate(row.setting, (row[m], y), fontsize=6, va="center",
                            ha="left" if row[m] >= 0 else "right", xytext=(2 if row[m] >= 0 else -2, 0),
                            textcoords="offset points")
        ax.axvline(0, color="k", lw=0.6)
        ax.set_title(LABELS.get(m, m), fontsize=9)
        ax.set_xlabel("change from the base run (%)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_xlim(-1.35 * span, 1.35 * span)
    axes[0].set_yticks(range(len(order)), order)
    axes[0].set_ylim(-0.7, len(order) - 0.3)
    if title:
        fig.text(0.01, 0.005, title, fontsize=5)
    fig.tight_layout()
    return atomic.write_figure(fig, path, bbox_inches="tight")


UNITS = {"_kPa": "kPa", "_cm2": "cm²", "_pct": "%"}


def convergence(levels: pd.DataFrame, metrics: tuple[str, ...], path: str | Path) -> Path:
    """Each metric against the mesh's node count (log axis, ticks at the levels), one small panel per metric."""
    fig, axes = plt.subplots(1, len(metrics), figsize=(2.6 * len(metrics), 2.6), dpi=130)
    for ax, m in zip(np.atleast_1d(axes), metrics):
        ax.semilogx(levels["nodes"], levels[m], "o-")
        ax.set_title(LABELS.get(m, m), fontsize=9)
        ax.set_xlabel("nodes", fontsize=8)
        ax.set_ylabel(next((u for k, u in UNITS.items() if m.endswith(k)), ""), fontsize=8)
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xticks(levels["nodes"], [f"{n / 1000:.0f}k" for n in levels["nodes"]])
        ax.tick_params(labelsize=7)
    fig.tight_layout()
    return atomic.write_figure(fig, path, bbox_inches="tight")
