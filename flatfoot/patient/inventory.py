"""The input inventory of a patient: one row per surface, as shown by notebook 00_patient."""

from __future__ import annotations

import numpy as np
import pandas as pd

from flatfoot.geometry import proximity
from flatfoot.patient import frame
from flatfoot.patient.bones import segment_table
from flatfoot.patient.folder import Patient


def surface_table(patient: Patient, margin_mm: float = 10.0) -> pd.DataFrame:
    """Vertices, faces, watertightness, volume, bounding box and nearest neighbour of every surface.

    ``nearest_gap_mm`` is the signed gap to the nearest other bone (negative: the two overlap); for
    the skin row it is the least bone-to-skin clearance (negative: a bone pierces the skin).
    """
    segments = segment_table()
    neighbours = proximity.nearest_neighbours(patient.bones, margin_mm)
    clearance = proximity.skin_clearance(patient.bones, patient.skin) if patient.skin is not None else {}
    rows = []
    for name, mesh in patient.surfaces().items():
        lo, hi = mesh.bounds
        if name == "skin":
            nearest, gap = (min(clearance, key=clearance.get), min(clearance.values())) if clearance else ("", np.inf)
        else:
            nearest, gap = neighbours[name]
        rows.append({
            "surface": name,
            "segment": segments.get(name, ("skin", "skin"))[0],
            "group": segments.get(name, ("skin", "skin"))[1],
            "vertices": len(mesh.vertices),
            "faces": len(mesh.faces),
            "components": int(mesh.body_count),
            "watertight": bool(mesh.is_watertight),
            "volume_cm3": float(mesh.volume / 1000.0) if mesh.is_watertight else np.nan,
            "extent_x_mm": float(hi[0] - lo[0]),
            "extent_y_mm": float(hi[1] - lo[1]),
            "extent_z_mm": float(hi[2] - lo[2]),
            "nearest": nearest,
            "nearest_gap_mm": float(gap),
            "skin_clearance_mm": clearance.get(name, np.nan),
        })
    return pd.DataFrame(rows).set_index("surface")


def patient_summary(patient: Patient, table: pd.DataFrame) -> dict:
    """The figures of notebook 00_patient's ``summary.json``."""
    return {
        "patient_id": patient.id,
        "n_bones": len(patient.bones),
        "n_surfaces": len(table),
        "all_inputs_watertight": bool(table["watertight"].all()),
        "foot_length_mm": round(frame.foot_length_mm(patient.bones, patient.skin), 2),
        "body_mass_kg": patient.subject.body_mass_kg,
        "body_weight_N": round(patient.subject.body_weight_N, 2),
        "n_overlapping_bones": int((table.loc[list(patient.bones), "nearest_gap_mm"] < 0).sum()),
        "min_bone_gap_mm": round(float(table.loc[list(patient.bones), "nearest_gap_mm"].min()), 3),
        "min_skin_clearance_mm": round(float(np.nanmin(table["skin_clearance_mm"])), 3)
        if patient.skin is not None else None,
        "skin_given": patient.skin is not None,
        "mirrored": patient.mirrored,
    }
