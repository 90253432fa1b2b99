"""Shared fixtures: the phantom patient (generated once per session) and the default BodyParts3D foot."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh

from flatfoot import config, surfaces
from flatfoot.io import datasets, paths, surface_io
from flatfoot.patient import load_patient
from flatfoot.patient.phantom import write_phantom

DEFAULT_PATIENT = paths.DATA / "patients" / "bodyparts3d_right_foot"


@pytest.fixture(scope="session")
def phantom_dir(tmp_path_factory) -> Path:
    return write_phantom(tmp_path_factory.mktemp("phantom"))


@pytest.fixture(scope="session")
def phantom(phantom_dir):
    return load_patient(phantom_dir)


@pytest.fixture(scope="session")
def default_dataset() -> Path:
    """The verified BodyParts3D files, from FLATFOOT_DATA or the user cache (never downloaded by tests)."""
    try:
        return datasets.dataset_dir("bodyparts3d_right_foot", download=False)
    except datasets.DatasetError as err:
        pytest.fail(f"the default patient's data are needed by the tests: {err} "
                    "(run `make test` beside ../shared, or `make book` once to download them)")


@pytest.fixture(scope="session")
def default_patient(default_dataset):
    return load_patient(DEFAULT_PATIENT)


@pytest.fixture(scope="session")
def default_paper_surfaces(default_patient):
    """Chapter 1 of the paper profile on the default foot (the book's surfaces), computed once per session."""
    from flatfoot import surfaces

    return surfaces.prepare_surfaces(default_patient, config.load_profile("paper").settings().surface,
                                     verbose=False)


@pytest.fixture
def patient_copy(phantom_dir, tmp_path):
    """A fresh, writable copy of the phantom patient folder."""
    dest = tmp_path / "patient"
    shutil.copytree(phantom_dir, dest)
    return dest


def in_background(fn, *args):
    """Run ``fn(*args)`` in a fresh process (spawned: no forked VTK or BLAS state) while the test goes on in this
    one; returns a future. The test machines have two cores and most of this project's steps use one."""
    import multiprocessing  # noqa: PLC0415
    from concurrent.futures import ProcessPoolExecutor  # noqa: PLC0415

    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
    future = pool.submit(fn, *args)
    pool.shutdown(wait=False)
    return future


def make_command(*args: str) -> tuple[list[str], dict[str, str]]:
    """The project's make with ``args`` and its environment (without the calling make's flags, so the Makefile's own
    defaults hold), to run in ``paths.ROOT``."""
    return ["make", "--no-print-directory", *args], {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}


def make(*args: str) -> subprocess.CompletedProcess:
    """Run the project's make (:func:`make_command`)."""
    cmd, env = make_command(*args)
    return subprocess.run(cmd, cwd=paths.ROOT, capture_output=True, text=True, env=env, timeout=900)


def grid_box(lo, hi, h: float) -> trimesh.Trimesh:
    """A closed box surface triangulated on the global grid of spacing ``h`` with each square split along its
    (min corner, max corner) diagonal, so that two boxes on one grid share identical triangles where they touch."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    tris = []
    for k in range(3):
        i, j = [a for a in range(3) if a != k]
        u = np.arange(lo[i], hi[i] + h / 2, h)
        v = np.arange(lo[j], hi[j] + h / 2, h)
        for side in (lo[k], hi[k]):
            for u0, u1 in zip(u[:-1], u[1:]):
                for v0, v1 in zip(v[:-1], v[1:]):
                    q = np.zeros((4, 3))
                    q[:, k] = side
                    q[:, i] = [u0, u1, u1, u0]
                    q[:, j] = [v0, v0, v1, v1]
                    tris += [q[[0, 1, 2]], q[[0, 2, 3]]]
    tris = np.array(tris)
    m = trimesh.Trimesh(tris.reshape(-1, 3), np.arange(len(tris) * 3).reshape(-1, 3))
    m.merge_vertices(digits_vertex=9)
    trimesh.repair.fix_normals(m)
    assert m.is_watertight and m.volume > 0
    return m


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


@pytest.fixture(scope="session", autouse=True)
def bones_only_default_foot(request, tmp_path_factory):
    """:func:`_bones_only` (about 5 min of one core) in a second process from the session's first test on, so that
    it fills the cores' idle time over the whole suite, when the session holds the test that reads it
    (tests/surfaces/test_surfaces_pipeline.py); else None."""
    if not any("default_foot_without_its_skin" in item.name for item in request.session.items):
        return None
    request.getfixturevalue("default_dataset")
    return in_background(_bones_only, str(tmp_path_factory.mktemp("bones_only")))
