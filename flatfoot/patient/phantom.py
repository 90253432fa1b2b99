"""A synthetic phantom patient, generated in seconds and bit-for-bit the same every time.

Every canonical bone is one simple closed shape (an ellipsoid, or a capsule for the tibia and
fibula), laid out like a right foot with an arch, five rays and toes, inside a smooth foot-shaped
skin made as the zero level set of a soft union of ellipsoids and a leg capsule. The layout is a
table in ``data/phantom/``. Frame: x anterior (heel at x ≈ 0), y medial, z up, sole at z ≈ 0; mm.
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pyvista as pv
import trimesh

from flatfoot.io import atomic, paths
from flatfoot.io.pressure_grid import write_grid
from flatfoot.patient import bones as canon

LAYOUT = paths.DATA / "phantom"


def _rot_y(deg: float) -> np.ndarray:
    t = np.radians(deg)
    return np.array([[np.cos(t), 0.0, np.sin(t)], [0.0, 1.0, 0.0], [-np.sin(t), 0.0, np.cos(t)]])


def bone_surface(row: pd.Series, subdivisions: int = 3) -> trimesh.Trimesh:
    """One bone of the layout table: an ellipsoid (pitched about y) or a vertical capsule spanning z = cz…az."""
    if row["shape"] == "capsule":
        r, z0, z1 = row.ax_mm, row.cz_mm, row.az_mm
        mesh = trimesh.creation.capsule(height=z1 - z0 - 2 * r, radius=r, count=[16, 16])
        mesh.apply_translation([row.cx_mm, row.cy_mm, (z0 + z1) / 2])
        return mesh
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    v = sphere.vertices * [row.ax_mm, row.ay_mm, row.az_mm]
    v = v @ _rot_y(row.pitch_deg).T + [row.cx_mm, row.cy_mm, row.cz_mm]
    return trimesh.Trimesh(v, sphere.faces, process=False)


def _blob_field(points: np.ndarray, blobs: pd.DataFrame, k_mm: float = 8.0) -> np.ndarray:
    """Approximate signed distance (mm) to the soft union of the skin blobs (polynomial smooth minimum)."""
    field = None
    for b in blobs.itertuples():
        if b.shape == "capsule":
            z = np.clip(points[:, 2], b.cz_mm + b.ax_mm, b.az_mm - b.ax_mm)
            d = np.linalg.norm(points - np.c_[np.full(len(z), b.cx_mm), np.full(len(z), b.cy_mm), z], axis=1) - b.ax_mm
        else:
            s = np.array([b.ax_mm, b.ay_mm, b.az_mm])
            d = (np.linalg.norm((points - [b.cx_mm, b.cy_mm, b.cz_mm]) / s, axis=1) - 1.0) * s.min()
        if field is None:
            field = d
        else:
            h = np.clip(0.5 + 0.5 * (d - field) / k_mm, 0.0, 1.0)
            field = d * (1 - h) + field * h - k_mm * h * (1 - h)
    return np.maximum(field, -points[:, 2])  # flat sole at z = 0


def skin_surface(spacing_mm: float = 4.0) -> trimesh.Trimesh:
    """The phantom's closed skin: marching cubes of the blob field on a regular grid."""
    blobs = pd.read_csv(LAYOUT / "skin.csv")
    lo = np.array([-20.0, -70.0, -spacing_mm * 2])
    hi = np.array([260.0, 70.0, 240.0])
    dims = np.ceil((hi - lo) / spacing_mm).astype(int) + 1
    grid = pv.ImageData(dimensions=dims, spacing=(spacing_mm,) * 3, origin=lo)
    grid.point_data["f"] = _blob_field(np.asarray(grid.points), blobs)
    surf = grid.contour([0.0], scalars="f", method="marching_cubes").triangulate().clean()
    faces = surf.faces.reshape(-1, 4)[:, 1:]
    mesh = trimesh.Trimesh(np.asarray(surf.points), faces, process=True)
    mesh.fix_normals()
    return mesh


def phantom_surfaces() -> tuple[dict[str, trimesh.Trimesh], trimesh.Trimesh]:
    """(bones by canonical name, skin) of the phantom, in mm."""
    table = pd.read_csv(LAYOUT / "bones.csv").set_index("bone")
    missing = set(canon.CANONICAL_BONES) - set(table.index)
    if missing:
        raise ValueError(f"{LAYOUT / 'bones.csv'}: no row for {sorted(missing)}")
    return {name: bone_surface(table.loc[name]) for name in canon.CANONICAL_BONES}, skin_surface()


def footprint_grid(pitch_mm: float = 5.0, angle_deg: float = 15.0, mirror: bool = False,
                   margin_mm: float = 20.0) -> np.ndarray:
    """A synthetic platform picture (kPa) of the phantom's footprint (``data/phantom/footprint.csv``: paraboloid
    blobs p = peak·(1 − r²), the largest wins), turned by ``angle_deg`` on the plate, seen from above (or its mirror
    image), sampled at the centres of ``pitch_mm`` sensors. Rows run along the plate's y, heel toward row 0."""
    b = pd.read_csv(LAYOUT / "footprint.csv")
    t = np.radians(angle_deg)
    R = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    # foot coordinates (x anterior, y medial) → plate (X, Y): the foot's long axis along Y for angle 0; a right
    # foot seen from above has its medial side toward −X
    corners = np.array([[x, y] for x in (0, 250) for y in (-70, 70)]) @ np.array([[0, 1], [-1, 0]]) @ R.T
    lo, hi = corners.min(axis=0) - margin_mm, corners.max(axis=0) + margin_mm
    nx, ny = (np.ceil((hi - lo) / pitch_mm)).astype(int)
    X, Y = np.meshgrid(lo[0] + (np.arange(nx) + 0.5) * pitch_mm, lo[1] + (np.arange(ny) + 0.5) * pitch_mm)
    foot = np.column_stack([X.ravel(), Y.ravel()]) @ R @ np.array([[0, -1], [1, 0]])  # plate → foot (x, y)
    if mirror:
        foot[:, 1] = -foot[:, 1]
    P = np.zeros(len(foot))
    for r in b.itertuples():
        rho2 = ((foot[:, 0] - r.cx_mm) / r.ax_mm) ** 2 + ((foot[:, 1] - r.cy_mm) / r.ay_mm) ** 2
        P = np.maximum(P, r.peak_kPa * np.clip(1.0 - rho2, 0.0, None))
    return P.reshape(ny, nx)


def write_phantom(folder: str | Path) -> Path:
    """Write the phantom as a patient folder (``patient.toml``, ``bones/*.stl``, ``skin/skin.stl``, and a synthetic
    measured pressure grid ``pressure/platform.csv``)."""
    folder = Path(folder)
    bones, skin = phantom_surfaces()
    for name, mesh in bones.items():
        atomic.write_bytes(folder / "bones" / f"{name}.stl", mesh.export(file_type="stl"))
    atomic.write_bytes(folder / "skin" / "skin.stl", skin.export(file_type="stl"))
    with open(LAYOUT / "subject.toml", "rb") as fh:
        sub = tomllib.load(fh)["subject"]
    lines = ["# Synthetic phantom written by flatfoot.patient.phantom from data/phantom/; regenerate, don't edit.",
             "[subject]", f'id = "{sub["id"]}"', f'side = "{sub["side"]}"', f"body_mass_kg = {sub['body_mass_kg']}",
             f"height_m = {sub['height_m']}", "", "[units]", 'length = "mm"', "", "[bones]"]
    lines += [f'{name} = "bones/{name}.stl"' for name in bones]
    lines += ["", "[skin]", 'file = "skin/skin.stl"', ""]
    write_grid(folder / "pressure" / "platform.csv", footprint_grid(), 5.0,
               device="synthetic: flatfoot.patient.phantom.footprint_grid from data/phantom/footprint.csv, "
                      "not a measurement")
    lines += ["[pressure]", 'file = "pressure/platform.csv"', ""]
    atomic.write_text(folder / "patient.toml", "\n".join(lines))
    return folder


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Write the synthetic phantom patient folder.")
    parser.add_argument("folder", nargs="?", default=str(paths.BUILD / "patients" / "phantom"))
    print(write_phantom(parser.parse_args(argv).folder))


if __name__ == "__main__":
    main()
