"""Figures of the surgical-planning sweep: one panel per figure of merit with one marker per variant, and what each
operation's morph moved."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from flatfoot.io import atomic  # noqa: E402

#: (column, panel title, unit) of the sweep figure
PANELS = (("peak_pressure_kPa", "peak plantar pressure", "kPa"),
          ("contact_area_cm2", "contact area", "cm²"),
          ("medial_forefoot_share_pct", "medial forefoot share", "% of the load"),
          ("lateral_forefoot_share_pct", "lateral forefoot share", "% of the load"),
          ("midfoot_contact_area_cm2", "midfoot contact area", "cm²"),
          ("navicular_height_mm_standing", "navicular height, standing", "mm"),
          ("mearys_angle_deg_standing", "Meary's angle, standing", "deg"),
          ("joint_von_mises_mean_kPa", "talonavicular joint stress (mean von Mises)", "kPa"),
          ("calcaneal_pitch_deg_standing", "calcaneal pitch, standing", "deg"),
          ("talonavicular_coverage_deg_standing", "talonavicular coverage, standing", "deg"),
          ("plantar_fascia_strain_pct", "plantar fascia strain", "%"))
COLOURS = {"none": "0.55", "sham": "0.82", "noise": "0.9", "mco": plt.cm.Blues, "lcl": plt.cm.Oranges}


def _colours(table: pd.DataFrame) -> list:
    out = []
    for name, row in table.iterrows():
        c = COLOURS[row.operation]
        if row.operation in ("none", "sham", "noise"):
            out.append(c)
            continue
        sizes = sorted(table.loc[table.operation == row.operation, "size_mm"])
        out.append(c(0.45 + 0.45 * sizes.index(row.size_mm) / max(len(sizes) - 1, 1)))
    return out


def sweep(table: pd.DataFrame, path: str | Path, best: str | None = None, title: str | None = None,
          band: pd.Series | None = None) -> Path:
    """One panel per figure of merit: each variant a marker on a stem from the no-surgery value (dashed line), so
    that the changes show at their own scale (the axis is not drawn from zero); no surgery grey, the sham light
    grey, MCOs blue, LCLs orange (darker for larger); ``band`` (per figure, e.g. twice the noise band) shaded
    around the dashed line — without it, the sham's change; the best variant's label in bold; a variant that
    failed its physics checks drawn hollow, one that stopped left out."""
    panels = [p for p in PANELS if p[0] in table]
    ncol = 4
    nrow = int(np.ceil(len(panels) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.1 * ncol, 2.7 * nrow), dpi=130, squeeze=False)
    colours = _colours(table)
    x = np.arange(len(table))
    for ax, (col, name, unit) in zip(axes.ravel(), panels):
        y = table[col].to_numpy(float)
        base = float(table.loc["none", col]) if "none" in table.index else np.nan
        if np.isfinite(base):
            ax.axhline(base, color="0.3", lw=0.8, ls="--", zorder=1)
            d = float(band[col]) if band is not None and col in band else (
                abs(float(table.loc["sham", col]) - base) if "sham" in table.index else np.nan)
            if np.isfinite(d) and d > 0:
                ax.axhspan(base - d, base + d, color="0.85", alpha=0.7, lw=0, zorder=0)
        for xi, yi, c, ok in zip(x, y, colours, table.checks_pass.astype(bool)):
            if not np.isfinite(yi):
                continue
            if np.isfinite(base):
                ax.plot([xi, xi], [base, yi], color=c, lw=1.5, zorder=2)
            ax.scatter([xi], [yi], s=30, zorder=3, edgecolors=c if not ok else "k", linewidths=0.6,
                       facecolors="none" if not ok else [c])
        if np.all(y[np.isfinite(y)] == 0):
            ax.text(0.5, 0.8, "0 in every variant", transform=ax.transAxes, ha="center", fontsize=7, color="0.3")
        ax.set_title(name, fontsize=8)
        ax.set_ylabel(unit, fontsize=7)
        ax.set_xticks(x, table.label, rotation=60, ha="right", fontsize=6)
        for lab, v in zip(ax.get_xticklabels(), table.index):
            if v == best:
                lab.set_fontweight("bold")
        ax.tick_params(axis="y", labelsize=6)
        ax.margins(y=0.25)
    for ax in axes.ravel()[len(panels):]:
        ax.axis("off")
    if title:
        fig.text(0.01, 0.003, title, fontsize=5)
    fig.tight_layout()
    return atomic.write_figure(fig, path, bbox_inches="tight")


def morphs(mesh, morphed: dict, axes, path: str | Path, title: str | None = None) -> Path:
    """What each morph moved: per morphed mesh (label → :class:`~flatfoot.mesh.containers.VolumeMesh` with the
    unoperated ``mesh``'s nodes moved), its nodes seen from below (long × medial of the foot frame ``axes``, heel
    left) and from the front (medial × up), coloured by the displacement's size (mm); unmoved nodes in grey."""
    x0 = np.asarray(mesh.nodes_mm, float)
    q = axes.local(x0)  # long, medial, up (mm)
    fig, panels = plt.subplots(len(morphed), 2, figsize=(9, 3.2 * len(morphed)), dpi=130, squeeze=False,
                               gridspec_kw={"width_ratios": [2.2, 1]})
    for row, (label, m) in zip(panels, morphed.items()):
        u = np.linalg.norm(np.asarray(m.nodes_mm) - x0, axis=1)
        moved = u > 1e-6
        for ax, (i, j), name in zip(row, ((0, 1), (1, 2)), ("from below", "from the front")):
            ax.scatter(q[~moved, i], q[~moved, j], s=0.5, color="0.8", rasterized=True)
            sc = ax.scatter(q[moved, i], q[moved, j], s=0.8, c=u[moved], cmap="viridis", rasterized=True)
            ax.set_aspect("equal")
            ax.set_title(f"{label} {name}: {moved.mean():.0%} of the nodes moved, up to {u.max():.1f} mm"
                         if i == 0 else name, fontsize=8)
            ax.set_xlabel(("long", "medial")[i], fontsize=7)
            ax.set_ylabel(("medial", "up")[j - 1], fontsize=7)
            ax.tick_params(labelsize=6)
        fig.colorbar(sc, ax=row.tolist(), shrink=0.8, label="displacement (mm)")
    if title:
        fig.text(0.01, 0.003, title, fontsize=5)
    return atomic.write_figure(fig, path, bbox_inches="tight")
