"""The connective-tissue anatomy tables of ``data/anatomy/`` (paper §II.B), read and checked against the segments.

``ligaments.csv`` (62 rows), ``tendons.csv`` (9), ``tendon_waypoints.csv`` and ``fascia.csv`` (6 bands) name bones
by the model's segment names and places by directions of the foot frame (``frame.plantar_frame``): ``anterior``
(heel → toes), ``posterior``, ``medial``, ``lateral``, ``dorsal``/``proximal`` (up), ``plantar``/``distal`` (down),
combined with ``+`` (``medial+plantar``). Every length in the tables is in mm for the reference foot
(``REFERENCE_FOOT_LENGTH_MM``) and is scaled with the patient's foot length.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pandas as pd
import trimesh

from flatfoot.io import paths
from flatfoot.patient.frame import FootAxes

#: Length (mm) of the default BodyParts3D foot's bones, heel to toe tip along the plantar frame, for which the
#: millimetre figures of the anatomy tables are written (measured on chapter 1's surfaces, paper profile, with
#: ``foot_length``).
REFERENCE_FOOT_LENGTH_MM = 222.4

SIDES = ("anterior", "posterior", "medial", "lateral", "dorsal", "proximal", "plantar", "distal")

#: a bone's side toward a direction n: its faces whose normal · n is at least this (chapter 2's attachment rule)
MIN_FACING_COS = 0.3


def foot_scale(bones: dict[str, trimesh.Trimesh], axes: FootAxes) -> float:
    """Patient foot length / the reference foot length of the anatomy tables."""
    return foot_length(bones, axes) / REFERENCE_FOOT_LENGTH_MM


def foot_length(bones: dict[str, trimesh.Trimesh], axes: FootAxes) -> float:
    """Heel-to-toe length (mm) of the foot bones (all segments but tibia and fibula) along the plantar frame."""
    s = np.concatenate([axes.lengths(m.vertices) for n, m in bones.items() if n not in ("tibia", "fibula")])
    return float(s.max() - s.min())


class AnatomyError(ValueError):
    """A table of ``data/anatomy`` (or a patient's override) that names an unknown bone or direction."""


def direction(axes: FootAxes, spec: str) -> np.ndarray:
    """Unit vector of a direction spec such as ``"medial+plantar"`` in the foot frame."""
    basis = {"anterior": axes.long, "posterior": -axes.long, "medial": axes.medial, "lateral": -axes.medial,
             "dorsal": axes.up, "proximal": axes.up, "plantar": -axes.up, "distal": -axes.up}
    parts = [p.strip() for p in str(spec).split("+") if p.strip()]
    unknown = [p for p in parts if p not in basis]
    if not parts or unknown:
        raise AnatomyError(f"direction '{spec}': unknown part(s) {unknown or '(empty)'}; use {', '.join(SIDES)}")
    v = np.sum([np.asarray(basis[p], dtype=float) for p in parts], axis=0)
    return v / np.linalg.norm(v)


def extreme(x: np.ndarray, axes: FootAxes, spec: str) -> np.ndarray:
    """The vertex of ``x`` (n, 3) farthest along the direction ``spec`` (:func:`direction`)."""
    return x[np.argmax(x @ direction(axes, spec))]


def facing_vertices(mesh: trimesh.Trimesh, n: np.ndarray, min_cos: float = MIN_FACING_COS) -> np.ndarray:
    """Indices of the vertices of ``mesh`` all of whose faces face ``n`` (face normal · n ≥ ``min_cos``): the bone's
    side toward ``n``, where a structure attaches."""
    ok_face = mesh.face_normals @ n >= min_cos
    vf = mesh.vertex_faces
    good = np.where(vf >= 0, ok_face[np.maximum(vf, 0)], True).all(axis=1)
    return np.flatnonzero(good)


def waypoint_mark(x: np.ndarray, axes: FootAxes, scale: float, waypoint) -> np.ndarray:
    """A row of ``tendon_waypoints.csv`` on its bone's vertices ``x`` (n, 3): the vertex farthest along its
    ``extreme``, moved ``offset_mm`` (× the foot's ``scale``) along its ``offset_direction`` (mm)."""
    return extreme(x, axes, waypoint.extreme) + float(waypoint.offset_mm) * scale * direction(
        axes, waypoint.offset_direction)


def fascia_lane(x: np.ndarray, axes: FootAxes, scale: float, band) -> np.ndarray:
    """A row of ``fascia.csv`` on its origin bone's vertices ``x`` (n, 3): the vertex farthest along its
    ``origin_extreme``, moved ``origin_offset_medial_mm`` (× the foot's ``scale``) across the foot (mm). Chapter 2
    passes the free vertices of the bone's plantar side; a band's insertion is then the most ``posterior`` of the
    insertion bone's."""
    return extreme(x, axes, band.origin_extreme) + float(band.origin_offset_medial_mm) * scale * axes.medial


def _read(name: str, folder: Path | None) -> pd.DataFrame:
    path = Path(folder or paths.DATA / "anatomy") / name
    table = pd.read_csv(path, keep_default_na=False)
    table.attrs["path"] = str(path)
    return table


def _check_bones(table: pd.DataFrame, columns: list[str], key: str, segments: set[str]) -> None:
    for col in columns:
        bad = table.loc[~table[col].isin(segments), [key, col]]
        if len(bad):
            row = bad.iloc[0]
            raise AnatomyError(f"{table.attrs['path']}: {row[key]} names bone '{row[col]}' ({col}), "
                               f"which is not a segment of this patient ({len(bad)} such row(s))")


def _check_directions(table: pd.DataFrame, columns: list[str], key: str) -> None:
    for col in columns:
        for name, spec in zip(table[key], table[col]):
            parts = [p for p in str(spec).split("+") if p]
            if spec != "" and any(p not in SIDES and p != "interosseous" for p in parts):
                raise AnatomyError(f"{table.attrs['path']}: {name} has an unknown direction '{spec}' in {col}")


def ligaments(segments: set[str] | None = None, folder: Path | None = None) -> pd.DataFrame:
    """The ligament table: one row per ligament, its two bones, side, width/thickness and length bounds (mm).

    ``deep`` (true/false; false where a patient's table has no such column) marks a ligament that lies against a
    third bone's articular surface inside a joint's wall and is placed right after the interosseous ligaments
    (``connective.placement_order``)."""
    t = _read("ligaments.csv", folder)
    if "deep" not in t:
        t["deep"] = False
    if t["deep"].dtype != bool:
        raise AnatomyError(f"{t.attrs['path']}: column 'deep' must be true or false in every row "
                           f"(found {sorted(set(map(str, t['deep'])) - {'True', 'False'})})")
    if t["ligament"].duplicated().any():
        raise AnatomyError(f"{t.attrs['path']}: duplicate ligament names {list(t.ligament[t.ligament.duplicated()])}")
    if segments is not None:
        _check_bones(t, ["bone_a", "bone_b"], "ligament", segments)
    _check_directions(t, ["side", "toward"], "ligament")
    return t


def tendons(segments: set[str] | None = None, folder: Path | None = None) -> pd.DataFrame:
    """The tendon table (Table II force at 683 N, insertion bone, side and radius)."""
    t = _read("tendons.csv", folder)
    if segments is not None:
        _check_bones(t, ["insertion_bone"], "tendon", segments)
    _check_directions(t, ["insertion_side", "insertion_extreme"], "tendon")
    return t


def tendon_waypoints(segments: set[str] | None = None, folder: Path | None = None) -> pd.DataFrame:
    """Pulley and waypoint landmarks of each tendon, in order from the insertion toward the shank."""
    t = _read("tendon_waypoints.csv", folder).sort_values(["tendon", "order"], kind="stable")
    t.attrs["path"] = str(Path(folder or paths.DATA / "anatomy") / "tendon_waypoints.csv")
    if segments is not None:
        _check_bones(t, ["bone"], "tendon", segments)
    _check_directions(t, ["extreme", "offset_direction"], "tendon")
    return t


def fascia(segments: set[str] | None = None, folder: Path | None = None) -> pd.DataFrame:
    """The plantar-fascia bands: origin on the calcaneal tuberosity, insertion bone, width and thickness (mm)."""
    t = _read("fascia.csv", folder)
    if segments is not None:
        _check_bones(t, ["origin_bone", "insertion_bone"], "band", segments)
    _check_directions(t, ["origin_extreme"], "band")
    return t


def _structure_ends(folder: Path | None) -> pd.DataFrame:
    """One row per structure end of the tables (``structure``, ``bone``): both ends of each ligament, each tendon's
    insertion, both ends of each fascia band."""
    ligs, tens, fas = _read("ligaments.csv", folder), _read("tendons.csv", folder), _read("fascia.csv", folder)
    pairs = [(ligs.ligament, ligs.bone_a), (ligs.ligament, ligs.bone_b), (tens.tendon, tens.insertion_bone),
             (fas.band, fas.origin_bone), (fas.band, fas.insertion_bone)]
    return pd.concat([pd.DataFrame({"structure": s, "bone": b}) for s, b in pairs], ignore_index=True)


def attachment_ends(folder: Path | None = None) -> dict[str, int]:
    """Per bone: how many structure ends the tables attach to it. Each end takes a patch of the bone's faces."""
    return {str(b): int(k) for b, k in _structure_ends(folder).bone.value_counts().items()}


def attachment_crowding(surface_nodes: dict[str, int], not_placed: list[str] = (),
                        folder: Path | None = None) -> pd.DataFrame:
    """Per bone of ``surface_nodes`` (bone → its surface node count) that the tables attach anything to: the
    structure ends attached (:func:`attachment_ends`), surface nodes per end, and how many ends belong to the
    structures of ``not_placed``; fewest nodes per end first (the most crowded bones)."""
    ends = _structure_ends(folder)
    count = ends.bone.value_counts()
    missing = ends.bone[ends.structure.isin(list(not_placed))].value_counts()
    rows = [{"bone": b, "surface_nodes": int(n), "structure_ends": int(count[b]), "nodes_per_end": n / count[b],
             "ends_not_placed": int(missing.get(b, 0))} for b, n in surface_nodes.items() if b in count.index]
    return pd.DataFrame(rows).set_index("bone").sort_values("nodes_per_end", kind="stable")


#: Body weight of Table II's source (N).
TABLE_II_BODY_WEIGHT_N = 683.0


def table_ii(path: str | Path | None = None) -> dict[str, float]:
    """Tendon → force (N) at 683 N body weight."""
    path = Path(path or paths.DATA / "anatomy" / "tendons.csv")
    with open(path, newline="") as fh:
        return {r["tendon"]: float(r["force_at_683N_N"]) for r in csv.DictReader(fh)}


def scaled_tendon_forces(body_weight_N: float, share: float = 1.0) -> dict[str, float]:
    """Table II forces × (share · body weight / 683 N); ``share`` = 1 (paper: the whole body weight on one
    foot) or 0.5 (half the body weight per foot)."""
    if body_weight_N <= 0 or not 0 < share <= 1:
        raise ValueError(f"body weight must be positive and share in (0, 1], got {body_weight_N}, {share}")
    scale = share * body_weight_N / TABLE_II_BODY_WEIGHT_N
    return {name: force * scale for name, force in table_ii().items()}
