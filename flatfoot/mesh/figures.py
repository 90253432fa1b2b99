"""Figures of the volume mesh: the paper's Fig. 3 (a cross-section of the soft-tissue mesh with its bone cavities),
the plantar contact candidates with their tributary areas, and a quality histogram."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pyvista as pv  # noqa: E402

from flatfoot.io import atomic  # noqa: E402
from flatfoot.mesh.containers import (
    SOFT_TISSUE,  # noqa: E402
    VolumeMesh,
)
from flatfoot.mesh.quality import dihedral_angles_deg, radius_edge_ratio  # noqa: E402
from flatfoot.patient.frame import FootAxes, seen_from_above  # noqa: E402

#: Colour per material in the section; bone is left out, so its place shows as a cavity.
MATERIAL_COLOURS = {SOFT_TISSUE: "burlywood", "ligament": "firebrick", "tendon": "royalblue", "fascia": "gold"}


def grid(mesh: VolumeMesh) -> pv.UnstructuredGrid:
    """The mesh as a pyvista grid (mm) with cell data ``region``."""
    cells = np.c_[np.full(len(mesh.tets), 4), mesh.tets].ravel()
    g = pv.UnstructuredGrid(cells, np.full(len(mesh.tets), pv.CellType.TETRA, dtype=np.uint8), mesh.nodes_mm)
    g.cell_data["region"] = mesh.region
    return g


def cross_section(mesh: VolumeMesh, axes: FootAxes, path: str | Path, offsets_mm=(0.0,), title: str | None = None,
                  clip_above_mm: float = 80.0, window_size=(1500, 520)) -> Path:
    """Fig. 3: the tets of every material but bone whose cells meet a sagittal plane (normal = medial axis) through
    the foot, ``offsets_mm`` medial of the foot's centre, drawn whole with their edges ("crinkle" cut), seen from the
    medial side. The bones' places are the cavities; tissue higher than ``clip_above_mm`` above the heel is hidden."""
    g = grid(mesh)
    material = np.asarray(mesh.materials, dtype=object)[mesh.region]
    centroid = mesh.nodes_mm[mesh.tets].mean(axis=1)
    low = axes.heights(centroid) <= clip_above_mm
    centre = mesh.nodes_mm[np.unique(mesh.tets[low])].mean(axis=0)
    p = pv.Plotter(shape=(1, len(offsets_mm)), off_screen=True, window_size=window_size, border=False)
    for k, off in enumerate(offsets_mm):
        p.subplot(0, k)
        origin = centre + off * axes.medial
        side = (mesh.nodes_mm[mesh.tets] - origin) @ axes.medial
        cut = (side.min(axis=1) <= 0) & (side.max(axis=1) >= 0) & low  # tets the plane passes through
        for mat, colour in MATERIAL_COLOURS.items():
            sel = np.flatnonzero(cut & (material == mat))
            if len(sel):
                p.add_mesh(g.extract_cells(sel), color=colour, show_edges=True, edge_color="black", line_width=0.4)
        p.camera.focal_point = origin
        p.camera.position = origin + 1000.0 * axes.medial
        p.camera.up = axes.up
        p.reset_camera()
        p.camera.zoom(1.6)
        where = "at the centre" if off == 0 else f"{abs(off):.0f} mm {'medial' if off > 0 else 'lateral'} of the centre"
        p.add_text(f"sagittal section {where}, seen from the medial side", font_size=9)
    p.subplot(0, 0)
    p.add_text("soft tissue (tan), ligaments (red), tendons (blue), fascia (gold); bone cavities empty"
               + (f"\n{title}" if title else ""), position="lower_left", font_size=7)
    with atomic.atomic_path(path) as tmp:
        p.screenshot(str(tmp))
    p.close()
    return Path(path)


def plantar_nodes(mesh: VolumeMesh, axes: FootAxes, path: str | Path, title: str | None = None,
                  side: str = "right") -> Path:
    """The contact candidates seen from above, as a footprint on a platform (heel at the bottom, toes up, so the
    medial side of a right foot is on the left, of a left foot on the right), coloured by tributary area (mm²)."""
    x = mesh.nodes_mm[mesh.node_sets["plantar"]]
    u, (across, xlabel) = axes.lengths(x), seen_from_above((x - axes.origin) @ axes.medial, side)
    fig, ax = plt.subplots(figsize=(4.2, 6.5), dpi=130)
    sc = ax.scatter(across, u, c=mesh.plantar_area_mm2, s=6, cmap="viridis")
    ax.set_aspect("equal")
    ax.set_xlabel(xlabel + ", seen from above")
    ax.set_ylabel("heel → toes (mm)")
    ax.set_title(f"{len(x)} plantar nodes, {mesh.plantar_area_mm2.sum() / 100:.0f} cm²", fontsize=9)
    fig.colorbar(sc, ax=ax, label="tributary area (mm²)", shrink=0.7)
    if title:
        fig.text(0.01, 0.005, title, fontsize=5)
    return atomic.write_figure(fig, path, bbox_inches="tight")


def quality_histogram(mesh: VolumeMesh, path: str | Path) -> Path:
    """Histograms of each tet's smallest dihedral angle (deg) and of its radius–edge ratio (log scale)."""
    dih = dihedral_angles_deg(mesh.nodes_mm, mesh.tets).min(axis=1)
    re = radius_edge_ratio(mesh.nodes_mm, mesh.tets)
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2), dpi=130)
    a.hist(dih, bins=np.arange(0, 72, 2), color="steelblue")
    a.set_xlabel("smallest dihedral angle of the tet (deg)")
    a.set_ylabel("tets")
    a.set_yscale("log")
    b.hist(re, bins=np.geomspace(0.6, max(re.max(), 1.0) * 1.01, 40), color="indianred")
    b.set_xscale("log")
    b.set_yscale("log")
    b.set_xlabel("radius–edge ratio (regular tet 0.61)")
    fig.tight_layout()
    return atomic.write_figure(fig, path, bbox_inches="tight")
