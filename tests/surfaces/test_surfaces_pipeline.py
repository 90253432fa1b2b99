"""The surfaces pipeline end to end (issue 3): acceptance, invariance to position, orientation, unit and side,
byte-identical outputs, and the bad inputs it must handle or refuse."""

from __future__ import annotations

import filecmp
from pathlib import Path

import numpy as np
import pytest
import trimesh
from conftest import DEFAULT_PATIENT, in_background

from flatfoot import config, surfaces
from flatfoot.io import surface_io
from flatfoot.patient import PatientError, UnitWarning, load_patient
from flatfoot.surfaces import repair
from flatfoot.surfaces.repair import SurfaceError

CI = surfaces.SurfaceParams(surface_node_budget=3000, skin_node_weight=0.4, nodes_per_attachment=0)


def write_copy(patient, dest: Path, transform: np.ndarray | None = None, unit: str = "mm", per_mm: float = 1.0,
               side: str = "right", drop_skin: bool = False, edit=None) -> Path:
    """A patient folder holding ``patient``'s surfaces moved by ``transform`` (mm), mirrored to a left foot
    if asked, written in ``unit`` (``per_mm`` file units per mm), with ``edit(name, mesh)`` applied last."""
    dest.mkdir(parents=True, exist_ok=True)
    T = np.eye(4) if transform is None else transform
    items = dict(patient.bones) if drop_skin else dict(patient.bones, skin=patient.skin)
    lines = ["[subject]", f'id = "{dest.name}"', f'side = "{side}"', f"body_mass_kg = {patient.subject.body_mass_kg}",
             f"height_m = {patient.subject.height_m}", "", "[units]", f'length = "{unit}"', "", "[bones]"]
    for name, mesh in items.items():
        m = mesh.copy()
        m.apply_transform(T)
        if side == "left":
            m = trimesh.Trimesh(m.vertices * [-1.0, 1.0, 1.0], m.faces[:, ::-1], process=False)
        m = trimesh.Trimesh(m.vertices * per_mm, m.faces, process=False)
        if edit is not None:
            m = edit(name, m)
        surface_io.write_surfaces(dest / "surfaces", {name: m})
        if name != "skin":
            lines.append(f'{name} = "surfaces/{name}.ply"')
    if not drop_skin:
        lines += ["", "[skin]", 'file = "surfaces/skin.ply"']
    (dest / "patient.toml").write_text("\n".join(lines) + "\n")
    return dest


def rigid(angles_deg=(23.0, -41.0, 67.0), shift_mm=(312.0, -187.5, 1044.0)) -> np.ndarray:
    T = trimesh.transformations.euler_matrix(*np.radians(angles_deg), axes="sxyz")
    T[:3, 3] = shift_mm
    return T


def _moved_in_metres(folder: str):
    """Chapter 1 (paper profile) of the default foot rotated, shifted and written in metres (``rigid``)."""
    moved = write_copy(load_patient(DEFAULT_PATIENT), Path(folder) / "moved_m", rigid(), unit="m", per_mm=1e-3)
    return _prepare(str(moved))


def _bones_only(folder: str):
    """The default foot without its skin (the README's bones-only path), chapters 1 and 2 at the paper profile as
    the book runs them (the surfaces written and read back): the patient, chapter 1's result, and chapter 2's
    summary, table, scale and each structure's patch bones."""
    from flatfoot import connective  # noqa: PLC0415

    settings = config.load_profile("paper").settings()
    p = load_patient(write_copy(load_patient(DEFAULT_PATIENT), Path(folder) / "bones_only", drop_skin=True))
    r = surfaces.prepare_surfaces(p, settings.surface, verbose=False)
    surfaces.save_prepared(r, Path(folder) / "surfaces")
    bones, skin, point, normal = surfaces.load_prepared(Path(folder) / "surfaces")
    ct = connective.build(bones, skin, point, normal, p.subject.body_weight_N, settings.connective, strict=False,
                          verbose=False)
    ends = {n: sorted(pt.bone for pt in s.patches) for n, s in ct.structures.items()}
    return p, r, (ct.summary, ct.table, ct.scale, ends)


@pytest.fixture(scope="module", autouse=True)
def beside(default_dataset, tmp_path_factory) -> dict:
    """The module's two longest runs (chapter 1 of the moved default foot, 80 s; chapters 1 and 2 of the default
    foot without its skin, about 4 min), started in second processes as the module begins, so they run beside its
    other tests (the machines have two cores)."""
    return {"moved_in_metres": in_background(_moved_in_metres, str(tmp_path_factory.mktemp("moved"))),
            "bones_only": in_background(_bones_only, str(tmp_path_factory.mktemp("bones_only")))}


@pytest.fixture(scope="module")
def phantom_result(phantom):
    return surfaces.prepare_surfaces(phantom, CI, verbose=False)


def test_phantom_meets_every_criterion(phantom_result):
    checks = surfaces.acceptance(phantom_result, CI)
    assert checks["met"].all(), checks[~checks["met"]].to_string()
    s = phantom_result.summary
    assert s["n_bone_segments"] == 17 and not s["envelope_generated"] and s["input_decimated"] == "none"
    assert set(phantom_result.table.index) == set(phantom_result.bones) | {"skin"}


def test_same_inputs_give_byte_identical_outputs(phantom, phantom_result, tmp_path):
    surfaces.save_prepared(phantom_result, tmp_path / "one")
    surfaces.save_prepared(surfaces.prepare_surfaces(phantom, CI, verbose=False), tmp_path / "two")
    names = sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one").rglob("*") if p.is_file())
    assert len(names) == 20 + 2  # 20 surfaces, the table and the cut plane
    match, mismatch, errors = filecmp.cmpfiles(tmp_path / "one", tmp_path / "two", [str(n) for n in names],
                                               shallow=False)
    diff = {n: [(x, y) for x, y in zip((tmp_path / "one" / n).read_text().splitlines(),
                                       (tmp_path / "two" / n).read_text().splitlines()) if x != y]
            for n in mismatch if n.endswith((".csv", ".json"))}
    assert not mismatch and not errors, diff


def test_a_left_foot_copy_gives_the_same_surfaces(phantom, phantom_result, tmp_path):
    left = load_patient(write_copy(phantom, tmp_path / "left", side="left"))
    assert left.mirrored
    r = surfaces.prepare_surfaces(left, CI, verbose=False)
    for name, mesh in phantom_result.bones.items():
        assert np.array_equal(r.bones[name].vertices, mesh.vertices) and np.array_equal(r.bones[name].faces, mesh.faces)


@pytest.mark.slow
def test_the_default_foot_mirrored_and_labelled_left_is_read_as_the_default_foot(default_patient, tmp_path):
    """Issue 38, on the default foot: its mirror image labelled ``side = "left"`` enters chapter 1 as exactly the
    right foot (x → −x twice is exact), so every chapter gives the right foot's figures; what leaves the pipeline
    is mirrored back to the left foot's frame (tests/standing/test_febio.py) and its plantar maps are drawn as a left
    foot's (tests/standing/test_pressure.py)."""
    left = load_patient(write_copy(default_patient, tmp_path / "left", side="left"))
    assert left.mirrored and not default_patient.mirrored
    for name, mesh in [*default_patient.bones.items(), ("skin", default_patient.skin)]:
        got = left.skin if name == "skin" else left.bones[name]
        assert np.array_equal(got.vertices, mesh.vertices) and np.array_equal(got.faces, mesh.faces), name


def _shank_150_mm_longer(name, m):
    """The tibia and fibula stretched 150 mm up past the skin's top (their top 5 mm moved): a whole shank bone, as
    BodyParts3D's, of which most lies above the skin."""
    if name not in ("tibia", "fibula"):
        return m
    v = m.vertices.copy()
    v[v[:, 2] > v[:, 2].max() - 5.0, 2] += 150.0
    return trimesh.Trimesh(v, m.faces, process=False)


def test_a_shank_bone_reaching_far_above_the_skin_is_cut_not_refused(phantom, tmp_path):
    """Issue 38, item 4: only what lies below the skin's top is checked against the skin (the default foot's tibia
    is whole: 70 % of it lay above its generated envelope and the bones-only path was refused)."""
    long = load_patient(write_copy(phantom, tmp_path / "long", edit=_shank_150_mm_longer))
    assert long.bones["tibia"].vertices[:, 2].max() > long.skin.vertices[:, 2].max() + 100.0
    r = surfaces.prepare_surfaces(long, CI, verbose=False)
    assert surfaces.acceptance(r, CI)["met"].all()
    assert r.bones["tibia"].vertices[:, 2].max() < long.skin.vertices[:, 2].max()


def _same_result(a, b, volume_tol_pct: float, node_tol: float):
    """Same surfaces up to round-off: volumes per surface, total nodes (a surface near a growth threshold
    may be simplified one step finer in one frame than in the other), the cut height."""
    ta, tb = a.table, b.table
    assert (ta["watertight"] & tb["watertight"]).all()
    rel = abs(tb["nodes_after"].sum() / ta["nodes_after"].sum() - 1)
    assert rel <= node_tol, (ta["nodes_after"] - tb["nodes_after"]).abs().sort_values().tail(3)
    dv = np.abs(tb["volume_cm3"] / ta["volume_cm3"] - 1) * 100
    assert dv.max() <= volume_tol_pct, dv.sort_values().tail(3)
    assert b.summary["shank_cut_height_mm"] == pytest.approx(a.summary["shank_cut_height_mm"], abs=0.01)


def test_a_moved_copy_in_metres_meets_the_same_criteria(phantom, phantom_result, tmp_path):
    folder = write_copy(phantom, tmp_path / "moved_m", rigid(), unit="m", per_mm=1e-3)
    moved = load_patient(folder)
    r = surfaces.prepare_surfaces(moved, CI, verbose=False)
    checks = surfaces.acceptance(r, CI)
    assert checks["met"].all(), checks[~checks["met"]].to_string()
    _same_result(phantom_result, r, volume_tol_pct=0.5, node_tol=0.05)


PAPER = config.load_profile("paper").settings().surface


def _prepare(folder: str):
    return surfaces.prepare_surfaces(load_patient(folder), PAPER, verbose=False)


@pytest.mark.slow
def test_default_foot_moved_and_in_metres_matches_the_default_foot(default_paper_surfaces, beside):
    """The default foot and a rotated, translated copy given in metres, at the paper profile: both meet every
    criterion of issue 3, with the same surfaces.

    The joint gaps are carved on grids aligned with the foot's own axes, so the carved volumes do not depend on
    the pose (on grids aligned with the scan the lateral cuneiform lost 8.7 % in one pose and 10.8 % in the other).
    What remains is round-off, and simplification taking a surface one step finer in one pose than the other.
    """
    base, r = default_paper_surfaces, beside["moved_in_metres"].result()
    for result in (base, r):
        checks = surfaces.acceptance(result, PAPER)
        assert checks["met"].all(), checks[~checks["met"]].to_string()
    _same_result(base, r, volume_tol_pct=0.5, node_tol=0.05)
    for key in ("total_bone_volume_change_pct", "carving_volume_change_pct", "max_volume_change_pct"):
        assert r.summary[key] == pytest.approx(base.summary[key], abs=0.01), key


# --- bad inputs (issue 3, item 9) -------------------------------------------------------------------------

def test_metres_declared_as_millimetres_are_detected_and_rescaled(phantom, tmp_path):
    folder = write_copy(phantom, tmp_path / "metres", per_mm=1e-3)  # files in metres, patient.toml says mm
    with pytest.warns(UnitWarning, match=r"patient\.toml: \[units\] length = 'mm' gives a foot 0\.2\d* mm long.*in m "):
        p = load_patient(folder)
    assert np.allclose(p.bones["talus"].vertices, phantom.bones["talus"].vertices, atol=1e-9)


def test_a_foot_of_no_plausible_size_is_refused(phantom, tmp_path):
    folder = write_copy(phantom, tmp_path / "tiny", per_mm=1e-6)
    with pytest.raises(PatientError, match=r"patient\.toml: the foot bones are .* no length unit makes that a foot"):
        load_patient(folder)


def _navicular_moved_away(name, m):
    return trimesh.Trimesh(m.vertices + [0, 0, -300.0], m.faces) if name == "navicular" else m


def _skin_cut_at_60_mm(name, m):
    return trimesh.intersections.slice_mesh_plane(m, [0, 0, -1.0], [0, 0, 60.0], cap=False) if name == "skin" else m


@pytest.mark.parametrize("edit,message", [
    (_navicular_moved_away, r"navicular\.ply: the bone lies 100% outside the skin"),
    (_skin_cut_at_60_mm, r"skin\.ply: the skin does not reach the cut height .* it ends at"),
])
def test_unusable_inputs_are_refused_naming_the_file(phantom, tmp_path, edit, message):
    p = load_patient(write_copy(phantom, tmp_path / "bad", edit=edit))
    with pytest.raises(SurfaceError, match=message):
        surfaces.prepare_surfaces(p, CI, verbose=False)


def test_a_placeholder_bone_is_refused_as_too_coarse(phantom, tmp_path):
    def boxed(name, m):
        return trimesh.creation.box(bounds=m.bounds) if name == "navicular" else m

    with pytest.raises(PatientError, match=r"navicular\.ply: bone 'navicular': 12 faces, too coarse for a segmented"):
        load_patient(write_copy(phantom, tmp_path / "boxed", edit=boxed))


def test_a_surface_finer_than_chapter_1_uses_is_decimated_with_a_note(phantom):
    fine = phantom.bones["talus"].subdivide().subdivide()  # the same shape on 16 times the faces
    out, notes = repair.limit_faces({"talus": fine, "cuboid": phantom.bones["cuboid"]}, 5000)
    assert out["cuboid"] is phantom.bones["cuboid"] and 4900 <= len(out["talus"].faces) <= 5000
    assert notes == [f"talus: {len(fine.faces):,} → {len(out['talus'].faces):,} faces"] and len(fine.faces) == 20480
    assert out["talus"].is_watertight and out["talus"].volume == pytest.approx(fine.volume, rel=2e-3)
    _, far, _ = trimesh.proximity.closest_point(fine, out["talus"].vertices)
    assert far.max() < 0.05  # mm: the decimated talus lies on the fine one


def test_a_self_intersecting_bone_is_repaired(phantom, tmp_path):
    def dent(name, m):
        if name != "cuboid":
            return m
        v = m.vertices.copy()
        top = int(np.argmax(v[:, 2]))
        v[top] -= [0, 0, 1.6 * np.ptp(v[:, 2])]  # pull one vertex through the bottom of the bone
        return trimesh.Trimesh(v, m.faces, process=False)

    p = load_patient(write_copy(phantom, tmp_path / "dented", edit=dent))
    from flatfoot.surfaces.repair import self_intersecting_faces

    assert len(self_intersecting_faces(p.bones["cuboid"])) > 0
    r = surfaces.prepare_surfaces(p, CI, verbose=False)
    assert r.summary["n_intersecting_faces"] == 0 and r.table.loc["cuboid", "self_intersections_removed"] > 0


@pytest.mark.slow
def test_the_default_foot_without_its_skin_gets_an_envelope_with_room_for_every_structure(beside):
    """Issue 38, item 4: the default foot without its skin gets a closed soft-tissue envelope with the fat pads of
    data/anatomy/soft_tissue.csv, which holds every tendon's and fascia band's course with the general layer around
    it; chapter 1's hard checks pass and chapter 2 places all 62 ligaments, 9 tendons and 6 fascia bands, clean.
    Before the courses were enclosed it placed 58 ligaments, 0 tendons and 0 fascia bands."""
    from flatfoot.patient import anatomy, frame
    from flatfoot.surfaces import corridors, envelope

    p, r, (summary, tab, scale, ends) = beside["bones_only"].result()
    assert p.skin is None and r.summary["envelope_generated"]
    # the generated skin is simplified farther from its 2 mm level set than the bound (1.45 mm when written): a soft
    # check; every hard one holds
    checks = surfaces.acceptance(r, PAPER)
    assert checks.loc[list(surfaces.HARD_CHECKS), "met"].all(), checks.to_string()
    pads = envelope.tissue_table()
    axes = frame.foot_axes(r.bones)
    courses = corridors.courses(p.bones)  # as chapter 1 drew them, on the bones before simplification
    assert len(courses) == 9 + 6

    def tissue_below(point):
        hits, _, _ = r.skin.ray.intersects_location([point], [-axes.up])
        return float(np.min((point - hits) @ axes.up))

    def under_a_course(point, depth_mm):  # a structure's tube passes below (under the hallux: its long flexor)
        for c in courses:
            d = point - corridors.along(c.line_mm, 1.0)
            below = ((d @ axes.up) > 0) & ((d @ axes.up) < depth_mm)
            if np.any(below & (np.linalg.norm(np.cross(d, axes.up), axis=1) < c.radius_mm + pads["general"])):
                return True
        return False

    calc = r.bones["calcaneus"].vertices
    assert tissue_below(calc[np.argmin(axes.heights(calc))]) == pytest.approx(pads["heel_pad"], abs=2.0)
    for k, head in enumerate(frame.metatarsal_heads(axes, r.bones), start=1):
        v = r.bones[f"metatarsal_{k}"].vertices
        near = v[np.linalg.norm(v - head, axis=1) < 15.0]
        low = near[np.argmin(axes.heights(near))]
        t = tissue_below(low)
        assert t >= pads["metatarsal_pad"] - 2.0, (k, t)
        assert t <= pads["metatarsal_pad"] + 2.0 or under_a_course(low, pads["metatarsal_pad"]), (k, t)
    # every millimetre of each course inside the skin by the structure's half-size; away from its round ends, by
    # the half-size and the general layer R, less what the skin's simplification took beyond its bound (the
    # envelope is made that much larger) and one 2 mm cell of its level set
    excess = max(float(r.table.loc["skin", "hausdorff_mm"]) - PAPER.max_hausdorff_mm, 0.0)
    for c in courses:
        R = c.radius_mm + pads["general"]
        pts = corridors.along(c.line_mm, 1.0)
        depth = trimesh.proximity.signed_distance(r.skin, pts)  # > 0 inside
        s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
        inner = (s > R) & (s < s[-1] - R)
        assert depth.min() >= c.radius_mm, (c.name, depth.min())
        assert np.all(depth[inner] >= R - excess - 2.0), (c.name, depth[inner].min(), R - excess - 2.0)
    # chapter 2 on it: every structure, clean, each ligament on exactly its two bones within its length bounds
    assert (summary["n_ligaments"], summary["n_tendons"], summary["n_fascia_bands"]) == (62, 9, 6), summary["failed"]
    assert summary["n_intersections"] == 0 and tab.closed.all() and tab.inside_skin.all()
    for row in anatomy.ligaments(set(r.bones)).itertuples():
        assert ends[row.ligament] == sorted((row.bone_a, row.bone_b)), row.ligament
        assert float(row.length_min_mm) * scale <= tab.length_mm[row.ligament] <= float(row.length_max_mm) * scale
