"""An FEBio 4.0 standing file read back: its schema-level checks, the model rebuilt from it, the round trip.

:func:`read` parses a ``.feb`` (:mod:`flatfoot.standing.febio` writes them) with the standard library's XML parser
and checks, before anything is built, what FEBio 4.0 itself requires of every section the standing case uses
(:func:`problems`): the root and its version, the sections in FEBio's order, every material with its type's
parameters, node ids 1…n with three coordinates, elements with their type's node count and positive volume,
consecutive element ids, every part with a domain and every domain with a material, every node set, surface,
surface pair, load curve and rigid body that something names. :func:`to_model` rebuilds the solver's model of
:mod:`flatfoot.fe.integrate` from the file alone (in the file's frame, SI units) and :func:`roundtrip` compares it
with the model the file was written from: the stiffness matrix and the static standing. Lengths in mm in the file.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from flatfoot.fe import assembly, constraints, contact, integrate
from flatfoot.fe.materials import lame
from flatfoot.fe.verification import face_areas
from flatfoot.geometry import mirror
from flatfoot.standing.febio import SPEC_VERSION
from flatfoot.standing.model import StandingModel

#: FEBio 4.0's top-level sections in the order its reader takes them (those this file type uses may not be missing)
SECTIONS = ("Module", "Control", "Globals", "Material", "Mesh", "MeshDomains", "Boundary", "Rigid", "Loads",
            "Contact", "Constraints", "Initial", "Discrete", "LoadData", "Output", "Step")
REQUIRED = ("Module", "Control", "Material", "Mesh", "MeshDomains")
#: the material types written here and the parameters each needs
MATERIAL_PARAMS = {"isotropic elastic": ("density", "E", "v"), "Ogden": ("density", "k", "c1", "m1"),
                   "rigid body": ("density", "center_of_mass")}
NODES_PER = {"tet4": 4, "hex8": 8, "tri3": 3, "quad4": 4}
RIGID_DOFS = ("Rx", "Ry", "Rz", "Ru", "Rv", "Rw")


class FebioFileError(ValueError):
    """A ``.feb`` file that breaks FEBio 4.0's rules (or is not a standing case); the message lists every problem."""


@dataclass
class FebFile:
    """What the file says, 0-based node indices, file units (mm, N, MPa)."""
    nodes_mm: np.ndarray  #: (N, 3) every node (the foot's, then the ground slab's)
    parts: dict[str, tuple[str, np.ndarray]]  #: part name → (element type, (k, nodes per element) connectivity)
    materials: dict[str, dict]  #: name → {"type": …, parameter: float or (3,) …}
    domains: dict[str, str]  #: part → material name
    node_sets: dict[str, np.ndarray]
    surfaces: dict[str, np.ndarray]
    surface_pairs: dict[str, tuple[str, str]]
    fixed: list[tuple[str, tuple[int, int, int]]]  #: (node set, held x/y/z) of each zero-displacement bc
    nodal_loads: list[tuple[str, str, np.ndarray]]  #: (name, node set, (3,) force per node in N)
    rigid_fixed: dict[str, set[str]]  #: rigid body (material name) → held DOFs
    #: prismatic joints: {"body_a", "body_b" (material names), "origin_mm", "axis", "force_N"}
    joints: list[dict]
    contacts: list[dict] = field(default_factory=list)  #: {"type", "surface_pair", "penalty", …}
    meta: dict = field(default_factory=dict)  #: the ``flatfoot-model`` comment (empty if absent)


def _floats(s: str | None) -> np.ndarray:
    return np.array([float(v) for v in (s or "").replace(" ", "").split(",") if v != ""])


def _ints(s: str | None) -> np.ndarray:
    return np.array([int(v) for v in (s or "").replace(" ", "").split(",") if v != ""], dtype=np.int64)


def _root_and_meta(path: Path) -> tuple[ET.Element, dict]:
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    try:
        root = ET.parse(path, parser=parser).getroot()
    except ET.ParseError as err:
        raise FebioFileError(f"{path}: not well-formed XML ({err})") from None
    meta = {}
    for c in root.iter(ET.Comment):
        if c.text and c.text.strip().startswith("flatfoot-model "):
            meta = json.loads(c.text.strip()[len("flatfoot-model "):])
    return root, meta


def problems(root: ET.Element) -> list[str]:
    """FEBio 4.0's rules that the file breaks, one line each (empty: none)."""
    out = []
    if root.tag != "febio_spec" or root.get("version") != SPEC_VERSION:
        return [f"the root must be <febio_spec version=\"{SPEC_VERSION}\">, got <{root.tag} "
                f"version=\"{root.get('version')}\">"]
    tags = [c.tag for c in root if isinstance(c.tag, str)]
    unknown = sorted(set(tags) - set(SECTIONS))
    out += [f"<{t}>: not a section of FEBio {SPEC_VERSION}" for t in unknown]
    known = [t for t in tags if t in SECTIONS]
    if known != sorted(known, key=SECTIONS.index) or len(set(known)) != len(known):
        out.append(f"sections out of FEBio's order or repeated: {known}")
    out += [f"section <{t}> is missing" for t in REQUIRED if t not in tags]
    if out:
        return out
    if root.find("Module").get("type") != "solid":
        out.append('<Module type="solid"/>: the standing case is a solid-mechanics model')
    ctrl = root.find("Control")
    out += [f"<Control> has no <{t}>" for t in ("analysis", "time_steps", "step_size") if ctrl.find(t) is None]
    mats = {}
    for m in root.find("Material"):
        if not isinstance(m.tag, str):
            continue
        name, typ = m.get("name"), m.get("type")
        if m.get("id") is None or name is None or typ not in MATERIAL_PARAMS:
            out.append(f"material {m.get('id')} '{name}': needs an id, a name and a type of {sorted(MATERIAL_PARAMS)}")
            continue
        out += [f"material '{name}' ({typ}) has no <{p}>" for p in MATERIAL_PARAMS[typ] if m.find(p) is None]
        mats[name] = typ
    mesh = root.find("Mesh")
    ids = [int(nd.get("id")) for nodes in mesh.findall("Nodes") for nd in nodes]
    n = len(ids)
    if ids != list(range(1, n + 1)):
        out.append("<Nodes>: node ids must run 1, 2, … n in order")
    bad = [nd.get("id") for nodes in mesh.findall("Nodes") for nd in nodes if len(_floats(nd.text)) != 3]
    if bad:
        out.append(f"<Nodes>: nodes {bad[:5]} do not have three coordinates")
    coords = None if bad or ids != list(range(1, n + 1)) else \
        np.array([_floats(nd.text) for nodes in mesh.findall("Nodes") for nd in nodes])
    eid, parts = 1, set()
    for el in mesh.findall("Elements"):
        typ, name = el.get("type"), el.get("name")
        if typ not in ("tet4", "hex8"):
            out.append(f"<Elements name=\"{name}\">: element type {typ!r} is not tet4 or hex8")
            continue
        parts.add(name)
        out += _element_problems(name, typ, el, eid, n, coords)
        eid += len(el)
    doms = {d.get("name"): d.get("mat") for d in root.find("MeshDomains")}
    out += [f"part '{p}' has no <SolidDomain>" for p in sorted(parts - set(doms))]
    out += [f"<SolidDomain name=\"{d}\">: no such part" for d in sorted(set(doms) - parts)]
    out += [f"<SolidDomain name=\"{d}\">: material '{m}' is not defined" for d, m in doms.items() if m not in mats]
    sets = {s.get("name"): _ints(s.text) for s in mesh.findall("NodeSet")}
    out += [f"node set '{s}': node ids outside 1…{n}" for s, v in sets.items()
            if len(v) and (v.min() < 1 or v.max() > n)]
    surfs = {}
    for s in mesh.findall("Surface"):
        facets = [(f.tag, _ints(f.text)) for f in s]
        if any(t not in ("tri3", "quad4") or len(c) != NODES_PER[t] or c.min() < 1 or c.max() > n for t, c in facets):
            out.append(f"surface '{s.get('name')}': facets must be tri3/quad4 of nodes 1…{n}")
        surfs[s.get("name")] = facets
    pairs = {}
    for sp_ in mesh.findall("SurfacePair"):
        a, b = sp_.findtext("primary"), sp_.findtext("secondary")
        out += [f"surface pair '{sp_.get('name')}': no surface '{s}'" for s in (a, b) if s not in surfs]
        pairs[sp_.get("name")] = (a, b)
    lcs = {lc.get("id") for lc in root.iter("load_controller")}
    for e in root.iter():
        if isinstance(e.tag, str) and e.get("lc") is not None and e.get("lc") not in lcs:
            out.append(f"<{e.tag}> uses load curve {e.get('lc')}, which <LoadData> does not define")
        if isinstance(e.tag, str) and e.get("node_set") is not None and e.get("node_set") not in sets:
            out.append(f"<{e.tag} name=\"{e.get('name')}\">: no node set '{e.get('node_set')}'")
    rigid = {name for name, t in mats.items() if t == "rigid body"}
    for e in root.iter("rb"):
        if e.text not in rigid:
            out.append(f"<rb>{e.text}</rb>: not a rigid-body material")
    rigid_ids = {m.get("id") for m in root.find("Material") if m.get("type") == "rigid body"}
    for j in root.iter("rigid_connector"):
        if j.get("type") != "rigid prismatic joint":
            out.append(f"rigid connector '{j.get('name')}': type {j.get('type')!r}, a rigid prismatic joint expected")
            continue
        out += [f"prismatic joint '{j.get('name')}': <{b}> is not a rigid body's material id"
                for b in ("body_a", "body_b") if j.findtext(b) not in rigid_ids]
        out += [f"prismatic joint '{j.get('name')}' has no <{t}>" for t in
                ("joint_origin", "translation_axis", "transverse_axis", "force_penalty", "moment_penalty")
                if j.find(t) is None]
        axes = [_floats(j.findtext(t)) for t in ("translation_axis", "transverse_axis")]
        if any(len(a) != 3 for a in axes) or abs(axes[0] @ axes[1]) > 1e-9 * np.prod([np.linalg.norm(a) for a in axes]):
            out.append(f"prismatic joint '{j.get('name')}': its translation and transverse axes must be "
                       "perpendicular 3-vectors")
    for c in root.iter("contact"):
        if c.get("surface_pair") not in pairs:
            out.append(f"contact '{c.get('name')}': no surface pair '{c.get('surface_pair')}'")
        if c.get("type") != "sliding-elastic" or float(c.findtext("penalty") or 0) <= 0:
            out.append(f"contact '{c.get('name')}': a sliding-elastic contact with a positive <penalty> expected")
    return out


def _element_problems(name: str, typ: str, el: ET.Element, first_id: int, n: int,
                      coords: np.ndarray | None) -> list[str]:
    """The rules one ``<Elements>`` part breaks: ids running on from ``first_id``, its type's node count, node ids
    in 1…``n``, and (tet4, given the ``coords``) a positive volume, nodes 1–3 anticlockwise seen from node 4."""
    ids = np.array([int(e.get("id")) for e in el], dtype=np.int64)
    wrong = np.flatnonzero(ids != first_id + np.arange(len(ids)))
    if len(wrong):
        return [f"part '{name}': element id {ids[wrong[0]]} where {first_id + wrong[0]} comes next (ids run on "
                "across parts)"]
    conn = [_ints(e.text) for e in el]
    for i, c in enumerate(conn):
        if len(c) != NODES_PER[typ] or c.min() < 1 or c.max() > n:
            return [f"part '{name}', element {ids[i]}: {len(c)} nodes, ids {c.min()}…{c.max()} "
                    f"({NODES_PER[typ]} nodes of 1…{n} needed)"]
    if typ != "tet4" or coords is None or not conn:
        return []
    x = coords[np.array(conn) - 1]  # (k, 4, 3)
    vol = np.linalg.det(x[:, 1:] - x[:, :1]) / 6
    flat = np.flatnonzero(vol <= 0)
    return [f"part '{name}': {len(flat)} tet4 elements with a volume ≤ 0 (first: element {ids[flat[0]]}); FEBio "
            "needs nodes 1–3 anticlockwise seen from node 4"] if len(flat) else []


def _params(m: ET.Element) -> dict:
    out = {"type": m.get("type"), "id": int(m.get("id"))}
    for p in m:
        if isinstance(p.tag, str):
            v = _floats(p.text)
            out[p.tag] = float(v[0]) if len(v) == 1 else v
    return out


def read(path: str | Path) -> FebFile:
    """The file's contents, after :func:`problems` found none (else :class:`FebioFileError` lists them)."""
    path = Path(path)
    root, meta = _root_and_meta(path)
    errs = problems(root)
    if errs:
        raise FebioFileError(f"{path}: not a valid FEBio {SPEC_VERSION} file:\n  " + "\n  ".join(errs))
    mesh = root.find("Mesh")
    nodes = np.array([_floats(nd.text) for nodes in mesh.findall("Nodes") for nd in nodes])
    parts = {el.get("name"): (el.get("type"), np.array([_ints(e.text) for e in el]) - 1)
             for el in mesh.findall("Elements")}
    surfaces = {s.get("name"): np.array([_ints(f.text) for f in s]) - 1 for s in mesh.findall("Surface")}
    fixed = [(bc.get("node_set"), tuple(int(bc.findtext(f"{a}_dof") or 0) for a in "xyz"))
             for bc in root.iter("bc") if bc.get("type") == "zero displacement"]
    loads = [(ld.get("name"), ld.get("node_set"), _floats(ld.findtext("value")))
             for ld in root.iter("nodal_load") if ld.get("type") == "nodal_force"]
    rfixed = {}
    for bc in root.iter("rigid_bc"):
        if bc.get("type") == "rigid_fixed":
            rfixed.setdefault(bc.findtext("rb"), set()).update(d for d in RIGID_DOFS if bc.findtext(f"{d}_dof") == "1")
    by_id = {m.get("id"): m.get("name") for m in root.find("Material")}
    joints = [{"body_a": by_id[j.findtext("body_a")], "body_b": by_id[j.findtext("body_b")],
               "origin_mm": _floats(j.findtext("joint_origin")), "axis": _floats(j.findtext("translation_axis")),
               "force_N": float(j.findtext("force") or 0.0)} for j in root.iter("rigid_connector")]
    contacts = [{"name": c.get("name"), "type": c.get("type"), "surface_pair": c.get("surface_pair"),
                 "penalty": float(c.findtext("penalty")), "fric_coeff": float(c.findtext("fric_coeff") or 0)}
                for c in root.iter("contact")]
    return FebFile(nodes, parts, {m.get("name"): _params(m) for m in root.find("Material")},
                   {d.get("name"): d.get("mat") for d in root.find("MeshDomains")},
                   {s.get("name"): _ints(s.text) - 1 for s in mesh.findall("NodeSet")}, surfaces,
                   {p.get("name"): (p.findtext("primary"), p.findtext("secondary"))
                    for p in mesh.findall("SurfacePair")},
                   fixed, loads, rfixed, joints, contacts, meta)


def as_built(feb: FebFile) -> FebFile:
    """The file in the frame the pipeline built it in: a left foot's file (``flatfoot-model`` comment
    ``mirrored_x``), written mirrored back to the patient's frame, mirrored again (points, vectors, cells; exact,
    :mod:`flatfoot.geometry.mirror`); any other file as it is."""
    if not feb.meta.get("mirrored_x"):
        return feb
    parts = {name: (t, mirror.cells(c, t)) for name, (t, c) in feb.parts.items()}
    surfaces = {name: mirror.cells(f, "tri3" if f.shape[1] == 3 else "quad4") for name, f in feb.surfaces.items()}
    loads = [(name, ns, mirror.points(v)) for name, ns, v in feb.nodal_loads]
    joints = [{**j, "origin_mm": mirror.points(j["origin_mm"]), "axis": mirror.points(j["axis"])} for j in feb.joints]
    return replace(feb, nodes_mm=mirror.points(feb.nodes_mm), parts=parts, surfaces=surfaces, nodal_loads=loads,
                   joints=joints)


@dataclass
class Rebuilt:
    """The solver's model rebuilt from a file, in the file's frame (SI)."""
    model: integrate.Model
    tets: np.ndarray  #: (ne, 4) the deformable elements
    lam_Pa: np.ndarray  #: (ne,) Lamé constants per tet
    mu_Pa: np.ndarray
    E_Pa: np.ndarray  #: (ne,) Young's modulus and Poisson's ratio per tet
    nu: np.ndarray
    plantar: np.ndarray  #: contact candidates (node ids)


def to_model(feb: FebFile) -> Rebuilt:
    """The static standing model of the file: linear tets of its ``isotropic elastic`` parts (an ``Ogden`` part
    is refused: its rebuild is the hyperelastic solve's), the held node sets, the nodal forces, the rigid body on
    the prismatic joint as the ground (the joint's axis its normal, its origin the pivot, its force the push) and
    the contact's penalty per candidate node (the ``flatfoot-model`` comment's eq. 4 values, else the file's
    pressure penalty times each node's third of its sole facets' areas)."""
    rigid = [name for name, m in feb.materials.items() if m["type"] == "rigid body"]
    solid = [(p, t, c) for p, (t, c) in feb.parts.items() if feb.domains[p] not in rigid]
    tets = np.vstack([c for _, t, c in solid if t == "tet4"])
    n = int(tets.max()) + 1
    for p, t, c in solid:
        m = feb.materials[feb.domains[p]]
        if t != "tet4" or m["type"] != "isotropic elastic":
            raise FebioFileError(f"part '{p}': {t} of a '{m['type']}' material; the linear rebuild takes tet4 parts "
                                 "of isotropic elastic materials")
    per_part = [(feb.materials[feb.domains[p]]["E"] * 1e6, feb.materials[feb.domains[p]]["v"], len(c))
                for p, _, c in solid]
    E, nu = (np.concatenate([np.full(k, v[i]) for *v, k in per_part]) for i in (0, 1))
    lam, mu = (np.concatenate([np.full(k, lame(e, v)[i]) for e, v, k in per_part]) for i in (0, 1))
    nodes = feb.nodes_mm[:n] * 1e-3
    K = assembly.stiffness(nodes, tets, lam, mu)
    Z = sp.csr_matrix(K.shape)
    held = [feb.node_sets[s] for s, dofs in feb.fixed if dofs == (1, 1, 1)]
    if len(held) != len(feb.fixed):
        raise FebioFileError("a zero-displacement bc holds only some DOFs; the standing case holds whole nodes")
    cons = constraints.fixed_nodes(np.unique(np.concatenate(held)), feb.meta.get("omega", 1000.0))
    f = np.zeros((n, 3))
    for _, node_set, value in feb.nodal_loads:
        np.add.at(f, feb.node_sets[node_set], value)
    fixed_bodies = [r for r in rigid if feb.rigid_fixed.get(r, set()) == set(RIGID_DOFS)]
    ground = [r for r in rigid if r not in fixed_bodies]
    joint = [j for j in feb.joints if set(ground) == {j["body_a"]} and j["body_b"] in fixed_bodies]
    if len(ground) != 1 or len(joint) != 1 or len(feb.joints) != 1:
        raise FebioFileError("the standing case's ground is one rigid body on one prismatic joint to a fixed rigid "
                             f"floor; this file has free rigid bodies {ground} and {len(feb.joints)} joints")
    if len(feb.contacts) != 1 or feb.contacts[0]["fric_coeff"] != 0:
        raise FebioFileError("one frictionless contact between the sole and the ground expected")
    primary = feb.surface_pairs[feb.contacts[0]["surface_pair"]][0]
    plantar = feb.node_sets.get("plantar", np.unique(feb.surfaces[primary]))
    if "contact_k_N_per_mm" in feb.meta:
        k = np.asarray(feb.meta["contact_k_N_per_mm"], float) * 1e3
    else:  # FEBio's own reading: the pressure penalty over each node's tributary area
        k = feb.contacts[0]["penalty"] * 1e9 * face_areas(nodes, feb.surfaces[primary])[plantar]
    pc = contact.PenaltyContact(plantar, k)
    j = joint[0]
    g = contact.Ground(force_N=j["force_N"], mass_kg=feb.meta.get("ground_mass_kg", 1.0), normal=j["axis"],
                       pivot_m=j["origin_mm"] * 1e-3)
    model = integrate.Model(nodes, K, Z, Z, cons, f.ravel(), pc, g)
    return Rebuilt(model, tets, lam, mu, E, nu, plantar)


def roundtrip(sm: StandingModel, path: str | Path, ours: integrate.State | None = None) -> dict:
    """The file at ``path`` (written from ``sm``) read back and rebuilt: the largest entry of K_file − K over the
    largest of K, and the static standing of both (largest displacement and contact-force differences over the
    largest of ours). ``ours``: ``sm``'s static equilibrium, when already solved. A left foot's file is compared
    in the pipeline's frame (:func:`as_built`)."""
    feb = read(path)
    rb = to_model(as_built(feb))
    m = sm.model
    dK = float(abs(rb.model.K - m.K).max() / abs(m.K).max())
    st_ours = ours or sm.static_state or integrate.static_equilibrium(m)
    st_file = integrate.static_equilibrium(rb.model)
    du = float(np.abs(st_file.u - st_ours.u).max() / np.abs(st_ours.u).max())
    df = float(np.abs(st_file.contact_f - st_ours.contact_f).max() / np.abs(st_ours.contact_f).max())
    return {"febio_roundtrip_K_rel_diff": dK, "febio_roundtrip_u_rel_diff": du,
            "febio_roundtrip_contact_force_rel_diff": df, "file": feb, "rebuilt": rb,
            "static_ours": st_ours, "static_file": st_file}
