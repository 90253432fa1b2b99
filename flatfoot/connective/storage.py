"""The placed structures on disk: one PLY per structure, ``structures.csv``, ``attachments.json``, ``tendons.json``."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import trimesh

from flatfoot.connective.structures import ConnectiveError, ConnectiveTissue
from flatfoot.io import atomic, surface_io


def save(ct: ConnectiveTissue, folder, forces_N: dict[str, float] | None = None) -> dict:
    """Write each structure (``structures/<name>.ply``, double precision), the table (``structures.csv``), the
    attachment patches as bone face indices (``attachments.json``), the tendon loading data (``tendons.json``:
    end-face vertex indices, pull direction, force in N) and what could not be placed or was placed by lifting
    another (``placement.json``) to ``folder``."""
    folder = Path(folder)
    paths_ = surface_io.write_surfaces(folder / "structures", {n: s.mesh for n, s in ct.structures.items()})
    atomic.write_text(folder / "structures.csv", ct.table.round(9).to_csv(float_format="%.6g"))
    patches = {n: [{"bone": pt.bone, "vertex": int(pt.vertex), "faces": [int(f) for f in pt.faces]}
                   for pt in s.patches] for n, s in ct.structures.items()}
    atomic.write_text(folder / "attachments.json", json.dumps(patches, indent=1) + "\n")
    tendons = {n: {"end_vertices": [int(v) for v in s.end_vertices],
                   "direction": [round(float(x), 12) for x in s.end_direction],
                   "force_N": None if forces_N is None else round(float(forces_N[n]), 9)}
               for n, s in ct.structures.items() if s.kind == "tendon"}
    atomic.write_text(folder / "tendons.json", json.dumps(tendons, indent=1) + "\n")
    placement = {"failed": ", ".join(ct.summary.get("failed", [])) or "none",
                 "swapped": ", ".join(ct.summary.get("swaps", {})) or "none"}
    atomic.write_text(folder / "placement.json", json.dumps(placement, indent=1) + "\n")
    return paths_


def load_saved(folder) -> tuple[dict[str, tuple[str, trimesh.Trimesh]], dict[str, dict]]:
    """Chapter 2's outputs read back from ``folder``: ``{name: (material, closed surface)}`` for every structure
    placed (the material is its kind: ligament, tendon or fascia) and the tendon loading data of ``tendons.json``
    (``end_vertices``, ``direction``, ``force_N``)."""
    folder = Path(folder)
    table_file, tendon_file = folder / "structures.csv", folder / "tendons.json"
    if not table_file.exists() or not tendon_file.exists():
        raise ConnectiveError(f"{folder}: no structures (structures.csv, tendons.json); run chapter 2 "
                              "(02_connective_tissue) for this patient first")
    rows = pd.read_csv(table_file)
    structures = {}
    for name, kind in zip(rows.structure, rows.kind):
        path = folder / "structures" / f"{name}.ply"
        if not path.exists():
            raise ConnectiveError(f"{path}: listed in {table_file.name} but missing")
        structures[name] = (kind, surface_io.read_surface(path))
    return structures, json.loads(tendon_file.read_text())
