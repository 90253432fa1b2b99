"""Figures of chapter 2: Fig. 2 (structures on the bones, coloured by type), the tendon lines of action, the
bones' crowding and close views of the rim plugs and the deep ligaments."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyvista as pv
import trimesh

from flatfoot.connective.build import ConnectiveTissue
from flatfoot.geometry.intersect import box_meets
from flatfoot.geometry.proximity import polydata, unsigned_distance
from flatfoot.io import atomic
from flatfoot.patient import render

KIND_COLOURS = {"ligament": "firebrick", "tendon": "royalblue", "fascia": "gold"}


def fig2(ct: ConnectiveTissue, bones: dict[str, trimesh.Trimesh], path: str | Path, title: str | None = None,
         clip_above_mm: float = 70.0) -> Path:
    """Fig. 2 of the paper: the structures on the bones in (a) dorsal and (b) plantar view, coloured by type."""
    surfaces = {f"bone:{n}": m for n, m in bones.items()}
    colours = {f"bone:{n}": "whitesmoke" for n in bones}
    for name, s in ct.structures.items():
        surfaces[name] = s.mesh
        colours[name] = KIND_COLOURS[s.kind]
    legend = "  ".join(f"{k}: {v}" for k, v in KIND_COLOURS.items())
    return render.render_surfaces(surfaces, colours, path, ct.axes, clip_above_mm=clip_above_mm,
                                  views=("dorsal", "plantar", "medial"), window_size=(1800, 620),
                                  title=(title + "   " if title else "") + legend, zoom=1.1)


def tendon_lines(ct: ConnectiveTissue, bones: dict[str, trimesh.Trimesh], forces_N: dict[str, float],
                 path: str | Path, mm_per_N: float = 0.5) -> Path:
    """Medial and posterior views of the bones (points) with each tendon's centre line and, at its proximal end,
    an arrow along its pull whose length is proportional to its force (``mm_per_N``)."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    ax3 = ct.axes
    pts = np.vstack([m.vertices for m in bones.values()])
    fig, axs = plt.subplots(1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [2.2, 1]})
    views = [("medial view", ax3.long, ax3.up, "heel → toes (mm)"),
             ("posterior view", ax3.medial, ax3.up, "lateral → medial (mm)")]
    cmap = plt.get_cmap("tab10")
    for k, (name, h, v, xlabel) in enumerate(views):
        a = axs[k]
        tips = []
        rel = pts - ax3.origin
        a.scatter(rel @ h, rel @ v, s=0.2, c="0.75", rasterized=True)
        for i, (tname, s) in enumerate((n, s) for n, s in ct.structures.items() if s.kind == "tendon"):
            line = s.centreline - ax3.origin
            a.plot(line @ h, line @ v, color=cmap(i % 10), lw=1.4, label=f"{tname.replace('_', ' ')} "
                                                                          f"({forces_N.get(tname, 0):.1f} N)")
            end = line[-1]
            f = forces_N.get(tname, 0.0) * mm_per_N * s.end_direction
            tips.append((end @ h + f @ h, end @ v + f @ v))
            if np.linalg.norm(f) > 0:
                a.annotate("", xy=(end @ h + f @ h, end @ v + f @ v), xytext=(end @ h, end @ v),
                           arrowprops={"arrowstyle": "->", "color": cmap(i % 10), "lw": 1.6})
        a.update_datalim(np.array(tips).reshape(-1, 2))  # the arrows stay in the picture
        a.autoscale_view()
        a.set_aspect("equal")
        a.set_title(name)
        a.set_xlabel(xlabel)
        a.set_ylabel("height above the heel origin (mm)")
    axs[0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Tendon lines of action; arrows: force × {mm_per_N:g} mm/N at the proximal end")
    fig.tight_layout()
    return atomic.write_figure(fig, path, dpi=130)


def crowding(crowd, path: str | Path) -> Path:
    """Surface nodes per attached structure end for each bone (``anatomy.attachment_crowding``), fewest first;
    bones where some structure end could not be placed in red, with that count beside the bar."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(8, 0.28 * len(crowd) + 1.2))
    y = np.arange(len(crowd))[::-1]
    short = crowd.ends_not_placed.to_numpy() > 0
    ax.barh(y, crowd.nodes_per_end, color=np.where(short, "firebrick", "0.6"))
    for yi, (v, k, e) in zip(y, crowd[["nodes_per_end", "ends_not_placed", "structure_ends"]].to_numpy()):
        label = f"{int(k)} of {int(e)} ends not placed" if k else f"{int(e)} end" + ("" if e == 1 else "s")
        ax.text(v + 0.5, yi, label, va="center", fontsize=7)
    ax.set_yticks(y, [b.replace("_", " ") for b in crowd.index], fontsize=8)
    ax.set_xlabel("surface nodes per attached structure end")
    ax.set_title("How crowded each bone is (red: some structure on it could not be placed)", fontsize=9)
    ax.set_xlim(0, crowd.nodes_per_end.max() * 1.35)
    fig.tight_layout()
    return atomic.write_figure(fig, path, dpi=130)


def rim_plugs(ct: ConnectiveTissue, bones: dict[str, trimesh.Trimesh], path: str | Path,
              title: str | None = None, view_mm: float = 45.0) -> Path | None:
    """One panel per rim plug, ``view_mm`` across: the plug (red) between its two bones (translucent), seen from
    outside the joint, from the direction of the plug's centre away from the midpoint of its bones' centroids.
    Writes nothing and returns None where there is no rim plug."""
    rims = [s for s in ct.structures.values() if s.shape == "rim"]
    return _closeups(ct, bones, rims, path, title, view_mm) if rims else None


def deep_ligaments(ct: ConnectiveTissue, bones: dict[str, trimesh.Trimesh], names, path: str | Path,
                   title: str | None = None, view_mm: float = 45.0, near_mm: float = 3.0) -> Path | None:
    """One panel per placed ligament of ``names`` (the table's ``deep`` ones), as :func:`rim_plugs` shows a rim plug,
    with what it lies against: the other bones (light blue) and structures (their type's colour, translucent) that
    come within ``near_mm`` of it. Writes nothing and returns None where none of them is placed."""
    shown = [ct.structures[n] for n in names if n in ct.structures]
    return _closeups(ct, bones, shown, path, title, view_mm, near_mm) if shown else None


def lies_against(s, bones: dict[str, trimesh.Trimesh], structures: dict, near_mm: float) -> tuple[list[str], list]:
    """The bones other than its own two, and the other structures, that come within ``near_mm`` of structure ``s``
    (least distance from its vertices to their surfaces; surfaces whose bounding boxes stay farther away are not
    measured)."""
    x = s.mesh.vertices
    lo, hi = x.min(axis=0), x.max(axis=0)

    def near(mesh: trimesh.Trimesh) -> bool:
        return box_meets(mesh, lo, hi, near_mm) and unsigned_distance(x, mesh).min() <= near_mm

    against = [b for b, m in bones.items() if b not in s.bones and near(m)]
    beside = [o for o in structures.values() if o.name != s.name and near(o.mesh)]
    return against, beside


def _closeups(ct: ConnectiveTissue, bones: dict[str, trimesh.Trimesh], shown: list, path: str | Path,
              title: str | None, view_mm: float, near_mm: float | None = None) -> Path:
    """A row of 380 × 420 panels, one per structure of ``shown`` (red) between its two bones (translucent),
    ``view_mm`` across, seen from its centre's side away from the midpoint of its bones' centroids; with
    ``near_mm``, the other bones and structures that come that close to it too (:func:`lies_against`), and the
    bones among them count in that midpoint."""
    plotter = pv.Plotter(shape=(1, len(shown)), off_screen=True, window_size=(380 * len(shown), 420), border=False)
    for k, s in enumerate(shown):
        plotter.subplot(0, k)
        centre = s.mesh.vertices.mean(axis=0)
        for b in s.bones:
            plotter.add_mesh(polydata(bones[b]), color="whitesmoke", opacity=0.45, smooth_shading=True)
        against, beside = lies_against(s, bones, ct.structures, near_mm) if near_mm is not None else ([], [])
        for b in against:
            plotter.add_mesh(polydata(bones[b]), color="lightsteelblue", opacity=0.35, smooth_shading=True)
        for o in beside:
            plotter.add_mesh(polydata(o.mesh), color=KIND_COLOURS[o.kind], opacity=0.3)
        plotter.add_mesh(polydata(s.mesh), color=KIND_COLOURS["ligament"])
        # seen from outside the bones around it: its own two and those it lies against
        out = centre - np.mean([bones[b].vertices.mean(axis=0) for b in (*s.bones, *against)], axis=0)
        out /= np.linalg.norm(out)
        up = ct.axes.long if abs(out @ ct.axes.up) > 0.8 else ct.axes.up
        plotter.camera.focal_point = centre
        plotter.camera.position = centre + 4 * view_mm * out
        plotter.camera.up = up
        plotter.camera.view_angle = float(np.degrees(2 * np.arctan(view_mm / 2 / (4 * view_mm))))
        text = f"{s.name.replace('_', ' ')}\n{s.length_mm:.1f} mm, {s.mesh.volume:.0f} mm³"
        if against or beside:  # short lines: the corner text shrinks to fit the panel's width
            text += f"\nagainst: {', '.join(a.replace('_', ' ') for a in against) or 'no other bone'}"
            text += f"\nand {len(beside)} structures (translucent)"
        plotter.add_text(text, font_size=8)
    return render.finish(plotter, path, title, font_size=6)
