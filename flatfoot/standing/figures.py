"""Figures of balanced standing: force balance and energy over time, Fig. 4a (nodal plantar pressure on the foot
outline), the pressure interpolated over the sole, and a pressure platform's picture with its banded colour scale
(tooling.md §5)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import BoundaryNorm  # noqa: E402
from matplotlib.tri import Triangulation  # noqa: E402

from flatfoot.fe.integrate import History  # noqa: E402
from flatfoot.io import atomic  # noqa: E402
from flatfoot.patient.frame import seen_from_above  # noqa: E402
from flatfoot.standing.pressure import BANDS_KPA, SensorGrid  # noqa: E402


def history(h: History, body_weight_N: float, path: str | Path) -> Path:
    """Left: ground push, contact force and the shank's reaction along the ground normal (N) over time; right:
    kinetic, strain and contact energy (J, log scale)."""
    t = h["t_s"] * 1e3
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.4), dpi=130)
    a.plot(t, h["ground_force_N"], "k--", label="ground push (body weight)")
    a.plot(t, h["contact_force_N"], label="Σ contact forces")
    a.plot(t, -h["reaction_normal_N"], label="− shank reaction (normal)")
    a.axhline(body_weight_N, color="grey", lw=0.5)
    a.set_xlabel("t (ms)")
    a.set_ylabel("force (N)")
    a.legend(fontsize=7)
    for name, label in (("kinetic_J", "kinetic"), ("strain_J", "strain"), ("contact_J", "contact")):
        b.semilogy(t, np.maximum(h[name], 1e-12), label=label)
    b.set_xlabel("t (ms)")
    b.set_ylabel("energy (J)")
    b.legend(fontsize=7)
    fig.tight_layout()
    return atomic.write_figure(fig, path, bbox_inches="tight")


def _bands(empty_white: bool = True):
    """The platforms' banded colour scale of :data:`BANDS_KPA`: (colour map, norm). ``empty_white``: values below
    the first band (no load) are white; otherwise they take the first band's colour."""
    cmap = plt.get_cmap("jet", len(BANDS_KPA) - 1)
    if empty_white:
        return cmap.with_extremes(under="white"), BoundaryNorm(BANDS_KPA, cmap.N, clip=False)
    return cmap, BoundaryNorm(BANDS_KPA, cmap.N, clip=True)


def _banded(ax, fig, mappable, label="pressure (kPa)"):
    cb = fig.colorbar(mappable, ax=ax, shrink=0.75, ticks=BANDS_KPA)
    cb.set_label(label)


def fig4a(s: np.ndarray, v_mm: np.ndarray, p_kPa: np.ndarray, length_mm: float, path: str | Path,
          title: str | None = None, side: str = "right") -> Path:
    """The plantar nodes seen from above (heel at the bottom, medial on the left for a right foot, on the right for
    a left one): the outline in grey, the nodes in contact coloured by pressure on the banded scale."""
    cmap, norm = _bands(empty_white=False)
    fig, ax = plt.subplots(figsize=(4.2, 6.5), dpi=130)
    x, xlabel = seen_from_above(v_mm, side)
    ax.scatter(x, s * length_mm, s=5, color="0.85")
    on = p_kPa > 0
    sc = ax.scatter(x[on], s[on] * length_mm, c=p_kPa[on], s=9, cmap=cmap, norm=norm)
    ax.set_aspect("equal")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("from the heel (mm)")
    ax.set_title(f"nodal pressure, peak {p_kPa.max():.0f} kPa", fontsize=9)
    _banded(ax, fig, sc)
    if title:
        fig.text(0.01, 0.005, title, fontsize=5)
    return atomic.write_figure(fig, path, bbox_inches="tight")


def pressure_map(s: np.ndarray, v_mm: np.ndarray, p_kPa: np.ndarray, length_mm: float, triangles: np.ndarray,
                 path: str | Path, title: str | None = None, side: str = "right") -> Path:
    """Plantar pressure as pedobarography draws it: (a) the nodal pressure (kPa) interpolated linearly over the
    sole's triangles (``triangles``: rows of indices into the plantar nodes) on the banded scale, white below the
    first band; (b) the same nodes as dots, those in contact coloured. Seen from above, heel at the bottom, medial
    on the left for a right foot, on the right for a left one."""
    cmap, norm = _bands()
    (x, xlabel), y = seen_from_above(v_mm, side), np.asarray(s, float) * length_mm
    fig, (a, b) = plt.subplots(1, 2, figsize=(7.6, 6.5), dpi=130, sharex=True, sharey=True)
    tri = Triangulation(x, y, np.asarray(triangles))
    top = max(float(p_kPa.max()), BANDS_KPA[-1])
    levels = [lev for lev in BANDS_KPA if lev > 0] + [top * 1.0001]
    a.triplot(tri, color="0.85", lw=0.3)
    im = a.tricontourf(tri, np.asarray(p_kPa, float), levels=levels, cmap=cmap, norm=norm)
    a.set_title(f"(a) interpolated over the sole, peak {p_kPa.max():.0f} kPa", fontsize=9)
    b.scatter(x, y, s=5, color="0.85")
    on = p_kPa > 0
    b.scatter(x[on], y[on], c=p_kPa[on], s=9, cmap=cmap, norm=norm)
    b.set_title(f"(b) nodes in contact: {int(on.sum())} of {len(on)}", fontsize=9)
    for ax in (a, b):
        ax.set_aspect("equal")
        ax.set_xlabel(xlabel)
    a.set_ylabel("from the heel (mm)")
    _banded(b, fig, im)
    if title:
        fig.text(0.01, 0.005, title, fontsize=5)
    return atomic.write_figure(fig, path, bbox_inches="tight")


def _platform_panel(ax, grid: SensorGrid, heading: str, side: str):
    cmap, norm = _bands()
    P = np.where(grid.force_N > 0, grid.pressure_kPa, -1.0)
    x, xlabel = seen_from_above(grid.v_edges_mm, side)
    im = ax.pcolormesh(x, grid.u_edges_mm, P, cmap=cmap, norm=norm)
    ax.set_aspect("equal")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("from the heel (mm)")
    ax.set_title(f"{heading}{grid.pitch_mm:g} mm sensors: peak {grid.pressure_kPa.max():.0f} kPa, "
                 f"{grid.contact_area_cm2:.0f} cm²", fontsize=9)
    return im


def platform(grid: SensorGrid, path: str | Path, title: str | None = None, side: str = "right") -> Path:
    """The sensor grid as a platform shows it: each sensor's pressure on the banded scale, empty sensors white
    (seen from above as :func:`pressure_map`)."""
    fig, ax = plt.subplots(figsize=(4.2, 6.5), dpi=130)
    _banded(ax, fig, _platform_panel(ax, grid, "", side))
    if title:
        fig.text(0.01, 0.005, title, fontsize=5)
    return atomic.write_figure(fig, path, bbox_inches="tight")


def fig4b(simulated: SensorGrid, measured: SensorGrid, path: str | Path, measured_label: str = "measured",
          title: str | None = None, side: str = "right") -> Path:
    """Fig. 4 side by side: the simulated footprint on sensors (left) and the measured platform picture aligned to
    its foot axis (right), on one banded scale and one length scale (seen from above as :func:`pressure_map`)."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(8.4, 6.5), dpi=130, sharey=True)
    _platform_panel(a, simulated, "(a) simulated,\n", side)
    im = _platform_panel(b, measured, f"(b) {measured_label},\n", side)
    lo = min(simulated.u_edges_mm[0], measured.u_edges_mm[0])
    hi = max(simulated.u_edges_mm[-1], measured.u_edges_mm[-1])
    a.set_ylim(lo, hi)
    _banded(b, fig, im)
    if title:
        fig.text(0.01, 0.005, title, fontsize=5)
    return atomic.write_figure(fig, path, bbox_inches="tight")


def peer_comparison(f_ours_N: np.ndarray, f_peer_N: np.ndarray, u_ours_m: np.ndarray, u_peer_m: np.ndarray,
                    path: str | Path, peer: str = "FElupe", title: str | None = None) -> Path:
    """Left: each contact candidate's force, ours against the peer solver's (N; the diagonal: agreement); right:
    the nodal displacement difference |u_peer − u_ours| over our largest displacement (log scale, every node)."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6), dpi=130)
    top = max(float(f_ours_N.max()), float(f_peer_N.max()), 1e-12)
    a.plot([0, top], [0, top], color="grey", lw=0.8)
    a.scatter(f_ours_N, f_peer_N, s=8)
    a.set_xlabel("contact force per node, flatfoot (N)")
    a.set_ylabel(f"contact force per node, {peer} (N)")
    d = np.linalg.norm(np.asarray(u_peer_m) - np.asarray(u_ours_m), axis=1) / np.abs(u_ours_m).max()
    b.hist(np.log10(np.maximum(d, 1e-18)), bins=50)
    b.set_xlabel(f"log₁₀ |u({peer}) − u(flatfoot)| / max |u|   (held nodes: −18)")
    b.set_ylabel("nodes")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return atomic.write_figure(fig, path, bbox_inches="tight")


def articulated(joint_forces_N: dict[str, float], rotations_deg: dict[str, tuple[float, float]], path: str | Path,
                title: str | None = None) -> Path:
    """Left: each opened joint's contact force (N); right: the reported joints' rotations under load, bonded
    against articulated (``rotations_deg``: joint → (bonded, articulated), deg)."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 3.8), dpi=130)
    names = list(joint_forces_N)
    a.barh(names, [joint_forces_N[n] for n in names])
    a.set_xlabel("contact force across the joint (N)")
    a.tick_params(axis="y", labelsize=6)
    keys = list(rotations_deg)
    x = np.arange(len(keys))
    b.bar(x - 0.2, [rotations_deg[k][0] for k in keys], 0.4, label="bonded")
    b.bar(x + 0.2, [rotations_deg[k][1] for k in keys], 0.4, label="articulated")
    b.set_xticks(x, keys, rotation=20, fontsize=8)
    b.set_ylabel("rotation under load (°)")
    b.legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return atomic.write_figure(fig, path, bbox_inches="tight")
