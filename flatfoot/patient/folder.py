"""Patient folders: ``patient.toml`` plus one surface file per bone, loaded and validated into a :class:`Patient`.

A patient folder looks like this (paths are relative to the folder, or to a known dataset when
``[files] dataset`` is given)::

    [subject]
    id = "my_patient"          # letters, digits, '-', '_' (names the run directory)
    side = "right"             # or "left": a left foot is mirrored to a right foot
    body_mass_kg = 62.0
    height_m = 1.68

    [units]
    length = "mm"              # mm, cm, m or in; converted to mm on load

    [files]                    # optional
    dataset = "bodyparts3d_right_foot"
    allow_outside = false      # paths that leave the folder (or the dataset) are refused unless true

    [bones]                    # one surface file (STL, OBJ, PLY, OFF) per canonical bone name
    talus = "bones/talus.stl"

    [skin]                     # optional: without it an envelope is generated later
    file = "skin/skin.stl"

    [shank]                    # optional
    cut_height_mm = 90.0       # height of the shank cut above the lowest point of the foot

    [pressure]                 # optional measured plantar pressure (CSV grid)
    file = "pressure.csv"

Every problem is reported as one :class:`PatientError` line naming the file or key and what to do.
"""

from __future__ import annotations

import math
import re
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from flatfoot.geometry import mirror as mirror_x
from flatfoot.io import datasets
from flatfoot.patient import bones as canon
from flatfoot.patient import frame

#: Accepted length units and their factor to millimetres.
LENGTH_UNITS_MM = {"mm": 1.0, "millimetre": 1.0, "millimeter": 1.0, "cm": 10.0, "m": 1000.0, "metre": 1000.0,
                   "meter": 1000.0, "in": 25.4, "inch": 25.4}
MESH_SUFFIXES = {".stl", ".obj", ".ply", ".off"}
#: a bone file with fewer faces is no segmentation (a bounding solid, a placeholder): the default foot's coarsest
#: bone, BodyParts3D's fifth distal phalanx, has 274 faces and the phantom's coarsest 512
MIN_BONE_FACES = 100
#: Plausible heel-to-toe bone length of a human foot (mm), from a small child's to a very large adult's.
FOOT_BONE_LENGTH_MM = (80.0, 400.0)


class UnitWarning(UserWarning):
    """The declared length unit contradicts the size of the foot; the surfaces were rescaled."""

#: Allowed keys per table (None: any canonical bone name).
SCHEMA = {
    "subject": {"id", "side", "body_mass_kg", "height_m"},
    "units": {"length"},
    "files": {"dataset", "allow_outside"},
    "bones": set(canon.CANONICAL_BONES),
    "skin": {"file"},
    "shank": {"cut_height_mm"},
    "pressure": {"file"},
}
REQUIRED_TABLES = ("subject", "units", "bones")


class PatientError(ValueError):
    """A patient folder is unusable; the message is one line naming the file or key and what to do."""


@dataclass(frozen=True)
class Subject:
    id: str
    side: str  #: side as given in patient.toml ("left" or "right")
    body_mass_kg: float
    height_m: float

    @property
    def body_weight_N(self) -> float:
        """Body weight with standard gravity, 9.80665 m/s²."""
        return self.body_mass_kg * 9.80665


@dataclass
class Patient:
    """A validated patient: surfaces in millimetres, always as a right foot."""
    toml_path: Path
    subject: Subject
    bones: dict[str, trimesh.Trimesh]  #: canonical name → surface (mm, right foot)
    bone_files: dict[str, Path]
    skin: trimesh.Trimesh | None
    skin_file: Path | None
    shank_cut_height_mm: float | None
    pressure_file: Path | None
    length_unit: str
    mirrored: bool  #: True when a left foot was mirrored (x → −x) to a right foot
    dataset: str | None = None  #: the known dataset the files come from, if any
    notes: list[str] = field(default_factory=list)

    @property
    def credit(self) -> str | None:
        """The credit line the data's licence requires wherever it is shown (None for the user's own data)."""
        return datasets.metadata(self.dataset)["credit"] if self.dataset else None

    @property
    def id(self) -> str:
        return self.subject.id

    @property
    def folder(self) -> Path:
        return self.toml_path.parent

    def surfaces(self) -> dict[str, trimesh.Trimesh]:
        """All surfaces by name: the bones, then ``skin`` if there is one."""
        out = dict(self.bones)
        if self.skin is not None:
            out["skin"] = self.skin
        return out

    def input_files(self) -> list[Path]:
        files = [self.toml_path, *self.bone_files.values()]
        return files + [f for f in (self.skin_file, self.pressure_file) if f is not None]

    def input_hashes(self) -> list[tuple[Path, str]]:
        """(file, SHA-256 of its contents) for every input file: what the patient's results depend on."""
        return [(f, datasets.sha256(f)) for f in self.input_files()]


def _fail(where, message: str):
    raise PatientError(f"{where}: {message}")


def _number(toml: Path, key: str, value, low: float, high: float, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(toml, f"{key} = {value!r} is not a number; give it in {unit}")
    if not low < value <= high:
        _fail(toml, f"{key} = {value} {unit} is impossible; expected a value in ({low}, {high}] {unit}")
    return float(value)


def _resolve(toml: Path, base: Path, key: str, value, outside_ok: bool = False) -> Path:
    if not isinstance(value, str) or not value.strip():
        _fail(toml, f"{key} must be a file name (a string), got {value!r}")
    path = (base / value).resolve()
    if not outside_ok and not path.is_relative_to(base.resolve()):
        _fail(toml, f"{key} = {value!r} leaves the patient folder ({path}); copy the file into {base} or set "
                    "[files] allow_outside = true")
    if not path.is_file():
        _fail(path, f"missing file (named by {key} in {toml}); check the name or the folder")
    return path


def _refuse_duplicates(toml: Path, files: dict[str, Path]) -> None:
    """Two bones read from one file, or from files of identical content, are refused naming both keys."""
    seen: dict[str, str] = {}
    for name, path in files.items():
        digest = datasets.sha256(path)
        if digest in seen:
            same = "the same file" if files[seen[digest]] == path else "files of identical content"
            _fail(toml, f"[bones] {seen[digest]} and [bones] {name} are {same} ({path.name}); give each bone its "
                        "own surface")
        seen[digest] = name


def _foot_length(meshes: dict[str, trimesh.Trimesh]) -> float:
    """Heel-to-toe extent of the foot bones along the calcaneus → forefoot direction (in the meshes' unit)."""
    heel = meshes["calcaneus"].vertices.mean(axis=0)
    fore = np.vstack([meshes[b].vertices for b in canon.METATARSALS if b in meshes]).mean(axis=0)
    axis = (fore - heel) / np.linalg.norm(fore - heel)
    pts = np.vstack([meshes[b].vertices for b in canon.FOOT_BONES if b in meshes]) @ axis
    return float(pts.max() - pts.min())


def _unit_mismatch(meshes, toml: Path, unit: str, scale: float) -> tuple[str, float] | None:
    """(actual unit, extra factor) when the foot is implausibly sized in mm but plausible in another unit."""
    lo, hi = FOOT_BONE_LENGTH_MM
    length = _foot_length(meshes)
    if lo <= length <= hi:
        return None
    for name in ("m", "cm", "in", "mm"):
        factor = LENGTH_UNITS_MM[name] / scale
        if name != unit and lo <= length * factor <= hi:
            return name, factor
    _fail(toml, f"the foot bones are {length:.4g} mm long heel to toe with [units] length = {unit!r}; no length unit "
                f"makes that a foot ({lo:g}–{hi:g} mm); check the files' scale")


def load_mesh(path: Path, what: str, scale_mm: float = 1.0, mirror: bool = False) -> trimesh.Trimesh:
    """Read one surface file into a triangle mesh in mm; unreadable, empty or non-finite meshes raise PatientError."""
    if path.suffix.lower() not in MESH_SUFFIXES:
        _fail(path, f"{what}: unsupported mesh format '{path.suffix}'; use one of {', '.join(sorted(MESH_SUFFIXES))}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as err:  # any reader failure becomes one line about this file
        _fail(path, f"{what}: unreadable mesh ({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}); "
                    "re-export it as binary STL")
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or len(mesh.vertices) < 4:
        _fail(path, f"{what}: {_what_is_in(path)}; re-export the segmentation")
    vertices = np.asarray(mesh.vertices, dtype=float)
    if not np.isfinite(vertices).all():
        n = int((~np.isfinite(vertices)).any(axis=1).sum())
        _fail(path, f"{what}: {n} vertices have NaN or infinite coordinates; repair or re-export the mesh")
    mesh.merge_vertices()  # STL stores each triangle's corners separately
    vertices = mirror_x.points(np.asarray(mesh.vertices, dtype=float) * scale_mm, mirror)
    faces = mirror_x.cells(mesh.faces, "tri3", mirror)  # a reflection flips orientation; keep normals outward
    return trimesh.Trimesh(vertices, faces, process=False)


def _what_is_in(path: Path) -> str:
    """Why a file that should hold a mesh gave none: empty, a truncated binary STL, another format's text, or bytes
    that are no mesh at all (for the one-line refusal)."""
    data = path.read_bytes()
    if not data:
        return "the file is empty (0 bytes)"
    head = data[:256].lstrip()
    if path.suffix.lower() == ".stl" and not head.lower().startswith(b"solid") and len(data) >= 84:
        n = int.from_bytes(data[80:84], "little")
        need = 84 + 50 * n
        if n and len(data) != need:
            return (f"a binary STL whose header counts {n:,} triangles ({need:,} bytes) but the file has "
                    f"{len(data):,} bytes: truncated or not an STL")
    if head[:2] in (b"v ", b"# ", b"o ", b"f ") or b"\nv " in data[:4096]:
        return f"it looks like OBJ text, not {path.suffix.upper()[1:]}: rename it to .obj"
    if head.startswith(b"ply"):
        return f"it looks like a PLY file, not {path.suffix.upper()[1:]}: rename it to .ply"
    return "the mesh is empty (no triangles)"


def _tables(toml: Path) -> dict:
    try:
        with open(toml, "rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as err:
        _fail(toml, f"not valid TOML ({err})")
    for table in doc:
        if table not in SCHEMA:
            _fail(toml, f"unknown table [{table}]; allowed tables: {', '.join(SCHEMA)}")
        if not isinstance(doc[table], dict):
            _fail(toml, f"'{table}' must be a table ([{table}])")
        unknown = sorted(set(doc[table]) - SCHEMA[table])
        if unknown:
            hint = ("canonical bone names are listed in flatfoot.patient.bones.CANONICAL_BONES" if table == "bones"
                    else f"allowed keys: {', '.join(sorted(SCHEMA[table]))}")
            _fail(toml, f"unknown key [{table}] {unknown[0]}; {hint}")
    for table in REQUIRED_TABLES:
        if table not in doc:
            _fail(toml, f"missing table [{table}]")
    return doc


def load_patient(folder: str | Path) -> Patient:
    """Load and validate the patient in ``folder`` (or the ``patient.toml`` path itself)."""
    folder = Path(folder).expanduser()
    toml = folder if folder.suffix == ".toml" else folder / "patient.toml"
    if not toml.is_file():
        _fail(toml, "no patient.toml here; a patient folder needs one (see flatfoot.patient)")
    toml = toml.resolve()
    doc = _tables(toml)

    sub = doc["subject"]
    for key in ("id", "side", "body_mass_kg", "height_m"):
        if key not in sub:
            _fail(toml, f"missing key [subject] {key}")
    pid = sub["id"]
    if not isinstance(pid, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}", pid):
        _fail(toml, f"[subject] id = {pid!r} must be 1–64 letters, digits, '.', '-' or '_' (it names the run folder)")
    side = sub["side"]
    if side not in ("left", "right"):
        _fail(toml, f"[subject] side = {side!r} must be \"left\" or \"right\"")
    subject = Subject(pid, side, _number(toml, "[subject] body_mass_kg", sub["body_mass_kg"], 0.0, 500.0, "kg"),
                      _number(toml, "[subject] height_m", sub["height_m"], 0.3, 2.8, "m"))

    unit = doc["units"].get("length")
    if unit is None:
        _fail(toml, "missing key [units] length (e.g. length = \"mm\")")
    if not isinstance(unit, str) or unit.strip().lower() not in LENGTH_UNITS_MM:
        _fail(toml, f"[units] length = {unit!r} cannot be converted to mm; use one of mm, cm, m, in")
    scale = LENGTH_UNITS_MM[unit.strip().lower()]

    base, dataset = toml.parent, None
    if "files" in doc and "dataset" in doc["files"]:
        name = dataset = str(doc["files"]["dataset"])
        try:
            base = datasets.dataset_dir(name)
        except datasets.DatasetError as err:
            _fail(toml, f"[files] dataset = {name!r}: {err}")

    missing = [b for b in canon.REQUIRED_BONES if b not in doc["bones"]]
    if missing:
        _fail(toml, f"missing required bone{'s' if len(missing) > 1 else ''} "
              + ", ".join(f"[bones] {b}" for b in missing)
              + "; give a surface file for every bone in flatfoot.patient.bones.REQUIRED_BONES")
    outside_ok = doc.get("files", {}).get("allow_outside", False) is True
    mirror = side == "left"
    bone_files, meshes = {}, {}
    for name in canon.CANONICAL_BONES:  # canonical order, whatever the order in the file
        if name in doc["bones"]:
            bone_files[name] = _resolve(toml, base, f"[bones] {name}", doc["bones"][name], outside_ok)
    _refuse_duplicates(toml, bone_files)
    for name, path in bone_files.items():
        meshes[name] = load_mesh(path, f"bone '{name}'", scale, mirror)
        if len(meshes[name].faces) < MIN_BONE_FACES:
            _fail(path, f"bone '{name}': {len(meshes[name].faces)} faces, too coarse for a segmented bone (fewer than "
                        f"{MIN_BONE_FACES}; the default foot's coarsest bone has 274); re-export the segmentation at "
                        "its full resolution")

    found, rays, shank = frame.handedness(meshes)
    if found != "right":  # for side = "left" the bones are mirrored above: a right foot either way, or a mismatch
        what = {"left": "are a left foot" if side == "right" else "are a right foot", "unclear": "show no clear side"}
        fix = (f'set [subject] side = "{"left" if side == "right" else "right"}"' if found == "left"
               else "check that every bone file holds the bone it is named for")
        _fail(toml, f"[subject] side = {side!r}, but the bones {what[found]} (the first metatarsal {rays:+.0f} mm "
                    f"medial of the fifth and the fibula {shank:+.0f} mm medial of the tibia, in a right foot's frame"
                    f"{' after the mirror of a left foot' if mirror else ''}); {fix}")

    skin = skin_file = None
    if "skin" in doc:
        if "file" not in doc["skin"]:
            _fail(toml, "missing key [skin] file (or remove the [skin] table to generate an envelope)")
        skin_file = _resolve(toml, base, "[skin] file", doc["skin"]["file"], outside_ok)
        skin = load_mesh(skin_file, "skin", scale, mirror)

    cut = None
    if "shank" in doc and "cut_height_mm" in doc["shank"]:
        cut = _number(toml, "[shank] cut_height_mm", doc["shank"]["cut_height_mm"], 0.0, 1000.0, "mm")
    pressure = None
    if "pressure" in doc:
        if "file" not in doc["pressure"]:
            _fail(toml, "missing key [pressure] file")
        pressure = _resolve(toml, base, "[pressure] file", doc["pressure"]["file"], outside_ok)

    notes = ["left foot mirrored to a right foot (x → −x)"] if mirror else []
    if scale != 1.0:
        notes.append(f"lengths converted from {unit} to mm (×{scale:g})")
    fix = _unit_mismatch(meshes, toml, unit, scale)
    if fix is not None:
        actual, factor = fix
        for m in [*meshes.values(), *([skin] if skin is not None else [])]:
            m.apply_scale(factor)
        msg = (f"{toml}: [units] length = {unit!r} gives a foot {_foot_length(meshes) / factor:.4g} mm long, which is "
               f"impossible; the surfaces are in {actual} (foot {_foot_length(meshes):.0f} mm) and were rescaled "
               f"×{factor:g}. "
               f"Set [units] length = \"{actual}\" to silence this warning")
        warnings.warn(msg, UnitWarning, stacklevel=2)
        notes.append(f"declared unit {unit!r} contradicted by the foot length; surfaces taken as {actual} "
                     f"(×{factor:g})")
    _refuse_odd_scale(meshes, bone_files)
    return Patient(toml, subject, meshes, bone_files, skin, skin_file, cut, pressure, unit, mirror, dataset, notes)


def _refuse_odd_scale(meshes: dict[str, trimesh.Trimesh], files: dict[str, Path], limit: float = 50.0) -> None:
    """A bone 50 times larger or smaller than the median bone (a foot's bones differ by less than 40: a distal
    phalanx against the tibia) is on another scale than the others, e.g. saved in metres: refused naming it."""
    size = {n: float(np.linalg.norm(np.ptp(m.vertices, axis=0))) for n, m in meshes.items()}
    median = float(np.median(list(size.values())))
    for name, d in size.items():
        ratio = d / median if median > 0 else 1.0
        if not 1.0 / limit < ratio < limit:
            _fail(files[name], f"bone '{name}' is {d:.4g} mm across, {ratio:.3g} times the median bone "
                               f"({median:.3g} mm): it is on another scale than the others (saved in "
                               f"{'metres' if 500 < 1 / ratio < 2000 else 'other units'}?); re-export it in the "
                               "patient's [units] length")
