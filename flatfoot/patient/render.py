"""Headless figures of surfaces and meshes with pyvista (static PNG, EGL, no X server)."""

from __future__ import annotations

import os

# Select EGL before any render window exists: no X server here, and VTK's X fallback warning would
# otherwise land in the book pages (tooling.md §4.3).
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")

from pathlib import Path  # noqa: E402

import matplotlib  # noqa: E402
import numpy as np  # noqa: E402
import pyvista as pv  # noqa: E402
import trimesh  # noqa: E402

from flatfoot.geometry.proximity import (
    polydata,  # noqa: E402
    signed_gap,
)
from flatfoot.io import atomic  # noqa: E402
from flatfoot.patient.frame import FootAxes  # noqa: E402

pv.OFF_SCREEN = True

#: One colour per bone group, so segments of a group share a hue family.
GROUP_CMAPS = {"shank": "Greys", "tarsal": "Oranges", "metatarsal": "Blues", "toe": "Greens"}
#: Credit line required wherever BodyParts3D data (or anything made from it) is shown.
BODYPARTS3D_CREDIT = ("BodyParts3D, © The Database Center for Life Science licensed under "
                      "CC Attribution-Share Alike 2.1 Japan")


def segment_colours(segments: dict[str, tuple[str, str]], names: list[str]) -> dict[str, tuple]:
    """A distinct RGB colour per segment, drawn from its group's colour map."""
    by_group: dict[str, list[str]] = {}
    for name in names:
        seg, group = segments.get(name, (name, "other"))
        by_group.setdefault(group, [])
        if seg not in by_group[group]:
            by_group[group].append(seg)
    colours = {}
    for group, segs in by_group.items():
        cmap = matplotlib.colormaps[GROUP_CMAPS.get(group, "Purples")]
        for k, seg in enumerate(segs):
            colours[seg] = cmap(0.4 + 0.45 * k / max(len(segs) - 1, 1))[:3]
    return {name: colours[segments.get(name, (name, "other"))[0]] for name in names}


def clip_below(mesh: trimesh.Trimesh, axes: FootAxes, height_mm: float) -> trimesh.Trimesh:
    """The part of ``mesh`` whose faces lie below ``height_mm`` (foot frame); for display only."""
    keep = (axes.heights(mesh.vertices)[mesh.faces] <= height_mm).all(axis=1)
    return trimesh.Trimesh(mesh.vertices, mesh.faces[keep], process=False)


def render_surfaces(surfaces: dict[str, trimesh.Trimesh], colours: dict[str, tuple], path: str | Path,
                    axes: FootAxes, skin: trimesh.Trimesh | None = None, clip_above_mm: float | None = None,
                    views: tuple[str, ...] = ("medial", "dorsal", "plantar"), window_size=(1500, 560),
                    title: str | None = None, zoom: float = 1.3) -> Path:
    """Render ``surfaces`` (and a translucent ``skin``) side by side from the named ``views`` to a PNG.

    Views are taken in the foot frame ``axes``: ``medial``/``lateral`` look along the medial axis,
    ``dorsal``/``plantar`` along the up axis. ``clip_above_mm`` hides everything higher than that
    above the heel (the long tibia, fibula and leg skin) so the foot fills the picture.
    """
    if clip_above_mm is not None:
        surfaces = {n: clip_below(m, axes, clip_above_mm) for n, m in surfaces.items()}
        skin = clip_below(skin, axes, clip_above_mm) if skin is not None else None
    surfaces = {n: m for n, m in surfaces.items() if len(m.faces)}
    plotter = pv.Plotter(shape=(1, len(views)), off_screen=True, window_size=window_size, border=False)
    centre = np.vstack([m.vertices for m in surfaces.values()]).mean(axis=0)
    directions = {"medial": (axes.medial, axes.up), "lateral": (-axes.medial, axes.up),
                  "dorsal": (axes.up, axes.long), "plantar": (-axes.up, axes.long)}
    for k, view in enumerate(views):
        plotter.subplot(0, k)
        for name, mesh in surfaces.items():
            plotter.add_mesh(polydata(mesh), color=colours.get(name, "ivory"), smooth_shading=True)
        if skin is not None and len(skin.faces):
            plotter.add_mesh(polydata(skin), color="tan", opacity=0.25)
        look, vup = directions[view]
        plotter.camera.focal_point = centre
        plotter.camera.position = centre + 1000.0 * look
        plotter.camera.up = vup
        plotter.reset_camera()
        plotter.camera.zoom(zoom)
        plotter.add_text(f"{view} view", font_size=10)
    return finish(plotter, path, title)


def finish(plotter: pv.Plotter, path: str | Path, title: str | None = None, font_size: int = 7) -> Path:
    """Write the plotter's picture to ``path`` (PNG, whole or not at all), ``title`` (e.g. the data's credit) at the
    foot of its first panel, and close it."""
    if title:
        plotter.subplot(0, 0)
        plotter.add_text(title, position="lower_left", font_size=font_size)
    with atomic.atomic_path(path) as tmp:
        plotter.screenshot(str(tmp))
    plotter.close()
    return Path(path)


def joint_section(before: tuple[trimesh.Trimesh, trimesh.Trimesh], after: tuple[trimesh.Trimesh, trimesh.Trimesh],
                  names: tuple[str, str], axes: FootAxes, path: str | Path, half_width_mm: float = 18.0,
                  title: str | None = None) -> Path:
    """Cross-section of two neighbouring bones before and after gap resolution (matplotlib PNG).

    The section plane passes through the deepest point of their contact and contains the line between
    their centroids and the foot's up axis, so the joint space is cut across.
    """
    import matplotlib.pyplot as plt  # noqa: PLC0415


    a0, b0 = before
    depth = signed_gap(a0.vertices, b0)
    point = a0.vertices[int(np.argmin(depth))]
    across = b0.centroid - a0.centroid
    normal = np.cross(across, axes.up)
    normal /= np.linalg.norm(normal)
    e1 = across - (across @ axes.up) * axes.up
    e1 /= np.linalg.norm(e1)
    fig, panels = plt.subplots(1, 2, figsize=(10, 4.6), sharex=True, sharey=True)
    colours = ("tab:orange", "tab:blue")
    for ax, (label, pair) in zip(panels, (("as segmented", before), ("gap resolved, simplified", after))):
        for mesh, colour, name in zip(pair, colours, names):
            lines = trimesh.intersections.mesh_plane(mesh, normal, point)
            for seg in lines:
                uv = np.c_[(seg - point) @ e1, (seg - point) @ axes.up]
                ax.plot(uv[:, 0], uv[:, 1], color=colour, lw=1.4)
            ax.plot([], [], color=colour, label=name.replace("_", " "))
        ax.set_title(label)
        ax.set_aspect("equal")
        ax.set_xlim(-half_width_mm, half_width_mm)
        ax.set_ylim(-half_width_mm * 0.75, half_width_mm * 0.75)
        ax.set_xlabel("across the joint (mm)")
        ax.grid(alpha=0.3)
    panels[0].set_ylabel("up (mm)")
    panels[0].legend(loc="lower left", fontsize=8)
    if title:
        fig.text(0.01, 0.01, title, fontsize=6, color="0.4")
    fig.tight_layout()
    return atomic.write_figure(fig, path, dpi=130)
