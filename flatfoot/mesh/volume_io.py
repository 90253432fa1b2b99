"""The volume mesh on disk: ``volume_mesh.npz`` (everything, for the next chapters) and VTU / XDMF copies for ParaView.

ParaView's cell data are numbers, so the VTU and XDMF files carry ``region`` (region id, 1-based as in TetGen) and
``material`` (the row of ``data/materials.csv``, 1-based) per tet; ``volume_mesh_legend.json`` names both. Node data:
``fixed``, ``plantar`` (0/1), ``plantar_area_mm2`` and ``tendon`` (1-based tendon number, 0 elsewhere). Coordinates
are in mm, as at the mesh boundary. Every file is written beside its final name and renamed when complete.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import tempfile
from pathlib import Path

import meshio
import numpy as np

from flatfoot.geometry import mirror
from flatfoot.io import atomic, paths
from flatfoot.mesh.containers import VolumeMesh

NAME = "volume_mesh"


def material_names(path: str | Path | None = None) -> list[str]:
    """The material names of ``data/materials.csv`` in row order: a tet's ``material`` code is its 1-based row."""
    with open(Path(path or paths.DATA / "materials.csv"), newline="") as fh:
        return [row["material"] for row in csv.DictReader(fh)]


def save(mesh: VolumeMesh, folder, paraview: bool = True, mirrored: bool = False) -> dict[str, Path]:
    """Write ``volume_mesh.npz``, the legend and (``paraview``) ``.vtu``, ``.xdmf`` + ``.h5`` to ``folder``; returns
    the paths. Without the ParaView copies (a mesh for the next chapters only) the npz is not compressed: for 709k
    tets 0.06 s instead of 1.9 s, 31 MB instead of 11 MB. ``mirrored``: the patient is a left foot built as its
    mirror image; the ParaView copies are mirrored back to the patient's frame (the npz, read by the next chapters,
    stays in the pipeline's)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    sets = {f"set:{k}": v for k, v in mesh.node_sets.items()}
    buf = io.BytesIO()
    (np.savez_compressed if paraview else np.savez)(
        buf, nodes_mm=mesh.nodes_mm, tets=mesh.tets, region=mesh.region, regions=np.array(mesh.regions),
        materials=np.array(mesh.materials), plantar_area_mm2=mesh.plantar_area_mm2, **sets)
    out = {"npz": atomic.write_bytes(folder / f"{NAME}.npz", buf.getvalue())}
    names = material_names()
    legend = {"region": {str(k + 1): n for k, n in enumerate(mesh.regions)},
              "material": {str(k + 1): n for k, n in enumerate(names)},
              "tendon": {str(k + 1): n.split(":", 1)[1] for k, n in enumerate(_tendon_sets(mesh))},
              "units": {"coordinates": "mm", "plantar_area_mm2": "mm^2"},
              "frame": ("a left foot: the npz is the right foot the pipeline built, the ParaView files are mirrored "
                        "back (x -> -x)") if mirrored else "the patient's"}
    out["legend"] = atomic.write_text(folder / f"{NAME}_legend.json", json.dumps(legend, indent=1) + "\n")
    if not paraview:
        return out
    m = _meshio(mesh, names, mirrored)
    tmp = Path(tempfile.mkdtemp(prefix=f".{NAME}.", dir=folder))
    try:
        m.write(tmp / f"{NAME}.vtu")
        m.write(tmp / f"{NAME}.xdmf")  # writes volume_mesh.h5 beside it, referenced by name
        for suffix in ("vtu", "h5", "xdmf"):
            os.replace(tmp / f"{NAME}.{suffix}", folder / f"{NAME}.{suffix}")
            out[suffix] = folder / f"{NAME}.{suffix}"
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def _tendon_sets(mesh: VolumeMesh) -> list[str]:
    return [k for k in mesh.node_sets if k.startswith("tendon:")]


def save_fields(mesh: VolumeMesh, path, point_data: dict[str, np.ndarray] | None = None,
                cell_data: dict[str, np.ndarray] | None = None, mirrored: bool = False) -> Path:
    """One VTU of the mesh with extra node fields (n,) or (n, 3) and tet fields (m,), e.g. a solution for
    ParaView, besides the region, material and node-set data of :func:`save`. ``mirrored``: as :func:`save`; the
    (n, 3) fields are vectors and are mirrored with the nodes."""
    m = _meshio(mesh, material_names(), mirrored)
    m.point_data.update({k: mirror.points(v, mirrored) if np.ndim(v) == 2 and np.shape(v)[1] == 3 else np.asarray(v)
                         for k, v in (point_data or {}).items()})
    m.cell_data.update({k: [np.asarray(v)] for k, v in (cell_data or {}).items()})
    path = Path(path)
    with atomic.atomic_path(path) as tmp:
        m.write(tmp, file_format="vtu")
    return path


def _meshio(mesh: VolumeMesh, material_names: list[str], mirrored: bool = False):
    unknown = sorted(set(mesh.materials) - set(material_names))
    if unknown:
        raise ValueError(f"materials {unknown} of the mesh are not in data/materials.csv")
    code = np.array([material_names.index(m) + 1 for m in mesh.materials], dtype=np.int32)
    n = len(mesh.nodes_mm)
    point = {k: np.zeros(n, dtype=np.int32) for k in ("fixed", "plantar", "tendon")}
    point["fixed"][mesh.node_sets.get("fixed", [])] = 1
    point["plantar"][mesh.node_sets.get("plantar", [])] = 1
    area = np.zeros(n)
    if "plantar" in mesh.node_sets:
        area[mesh.node_sets["plantar"]] = mesh.plantar_area_mm2
    point["plantar_area_mm2"] = area
    for k, name in enumerate(_tendon_sets(mesh), 1):
        point["tendon"][mesh.node_sets[name]] = k
    return meshio.Mesh(mirror.points(mesh.nodes_mm, mirrored),
                       [("tetra", mirror.cells(mesh.tets, "tet4", mirrored).astype(np.int64))], point_data=point,
                       cell_data={"region": [(mesh.region + 1).astype(np.int32)], "material": [code[mesh.region]]})


def load(folder) -> VolumeMesh:
    """Read ``volume_mesh.npz`` back (node sets and tributary areas included)."""
    path = Path(folder) / f"{NAME}.npz"
    if not path.exists():
        raise FileNotFoundError(f"{path}: no volume mesh here (run chapter 3, 03_volume_mesh, first)")
    with np.load(path) as d:
        sets = {k.split(":", 1)[1]: d[k] for k in d.files if k.startswith("set:")}
        return VolumeMesh(d["nodes_mm"], d["tets"], d["region"], [str(x) for x in d["regions"]],
                          [str(x) for x in d["materials"]], sets, d["plantar_area_mm2"])
