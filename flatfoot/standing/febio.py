"""The standing case as an FEBio 4.0 input file (``.feb``): what another solver of the field needs to re-run it.

The file holds the static standing of :func:`flatfoot.standing.model.build` — the paper's standing result is the
static equilibrium: the 0.1 s run ends within 1e-6 % of it (chapter 5) — in FEBio's own terms:

- **nodes and tet4 elements**, one part per mesh region (``calcaneus``, ``soft_tissue``, ``ligament_…``), each with
  the material of its stiffness group: ``isotropic elastic`` (E, ν, density of ``data/materials.csv``, stabiliser
  scales included) or, for a soft-tissue law of ``data/hyperelastic_laws.csv`` with U = κ/2 (ln J)², FEBio's
  uncoupled ``Ogden`` (c1 = 2μ, m1 = α, k = κ: FEBio's W = c1/m1² (Σ λ̃ᵢ^m1 − 3) + k/2 (ln J)²);
- the shank cut's nodes held (``zero displacement``); each tendon's end-face nodes loaded by a ``nodal_force`` of
  its share of the tendon force, ramped by load curve 1;
- the ground as a **rigid body**: a hex8 slab whose top face is the ground plane, guided by a ``rigid prismatic
  joint`` to a fixed rigid floor so that it only translates along the ground normal (the paper's ground), pushed
  by the joint's ``force`` of the body weight, ramped by load curve 1; the joint's constraint is a penalty
  (``JOINT_PENALTY`` times the contact's total stiffness);
- a ``sliding-elastic`` contact between the sole (the plantar skin facets, primary) and the slab's top
  (secondary), frictionless, penalty method, with the penalty as a pressure per length. The area penalty of the
  converged profiles *is* one (k_p); the paper's eq. 4 is a force per length per node (k = p_coef·E whatever the
  node's area), which FEBio's surface contacts cannot hold: the file gets the same total stiffness over the
  candidates, ε = k n / Σ A_i, and FEBio runs that area form.
- plot output of displacement, stress and contact pressure / gap / force.

The coordinates are the mesh's own (chapter 3's frame, mm) — for a left foot, built as its mirror image, mirrored
back to the patient's frame (:mod:`flatfoot.geometry.mirror`; the comment below says so) — written with 17
significant digits so that they read back bit for bit; units mm, N, MPa, s (tonne/mm³ densities), the convention
of FEBio's biomechanics users.
An XML comment ``flatfoot-model`` carries what FEBio has no place for (the per-node penalty of eq. 4, the
profile): :mod:`flatfoot.standing.febio_read` rebuilds the exact model from it; FEBio ignores it. A model FEBio
cannot represent is refused with an error naming the part (:class:`FebioExportError`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from flatfoot.fe.hyperelastic import load_laws
from flatfoot.geometry import mirror
from flatfoot.io import atomic
from flatfoot.mesh.node_sets import plantar_faces
from flatfoot.mesh.volume import VolumeMesh
from flatfoot.standing.model import StandingModel, StandingParams

SPEC_VERSION = "4.0"
#: the ground slab below the sole: its thickness and its margin around the sole's footprint (mm)
SLAB_MM = (5.0, 20.0)
#: the prismatic joint's force penalty over the contact's total stiffness (its moment penalty: the same times the
#: sole's length squared)
JOINT_PENALTY = 1e4
#: static analysis: the load curve 0 → 1 over this many steps of 1/n
TIME_STEPS = 10


class FebioExportError(ValueError):
    """A model (or a profile choice) that an FEBio 4.0 file cannot represent; the message names it."""


def refusals(sm: StandingModel, params: StandingParams) -> list[str]:
    """Why this model cannot be written as an FEBio 4.0 file (empty: it can)."""
    out = []
    if params.soft_tissue_element != "tet4":
        out.append(f"standing.soft_tissue_element = {params.soft_tissue_element!r}: FEBio has no average-nodal-"
                   "pressure tet (its UT4 is a different nodally integrated element), so the file would be another "
                   "model; export a profile with soft_tissue_element: tet4 (the paper's)")
    if params.soft_tissue_law:
        law = load_laws().get(params.soft_tissue_law)
        if law is None or law.volumetric != "log":
            out.append(f"standing.soft_tissue_law = {params.soft_tissue_law!r}: FEBio's uncoupled laws take "
                       "U = k/2 (ln J)²; this law's volumetric part is quadratic, κ/2 (J − 1)² "
                       "(data/hyperelastic_laws.csv); choose a law with volumetric 'log'")
    if params.articulated:
        out.append("standing.articulated = true: the file does not yet hold the opened joints' contact (FEBio's "
                   "sliding-elastic pairs could); export the bonded model (articulated: false)")
    if sm.model.linear is not None:
        out.append("the model has general linear constraints (Aᵀu = u_c): the file holds fixed nodes only")
    if sm.model.contact is None or sm.model.ground is None:
        out.append("the model has no ground contact: the standing case needs the plantar contact and the ground")
    elif sm.model.ground.rotates:
        out.append("standing.ground_rotates = true: the file's ground slides on a prismatic joint, which holds its "
                   "tilt; export a translating ground (ground_rotates: false)")
    return out


def _ints(a: np.ndarray) -> str:
    return ",".join(map(str, np.asarray(a, np.int64).tolist()))


def _vec(v) -> str:
    return ",".join(f"{float(x):.17g}" for x in v)


def _material(mid: int, name: str, sm: StandingModel, params: StandingParams) -> str:
    m = sm.materials[name]
    dens = f"<density>{m.density_kg_m3 * 1e-12:.17g}</density>"  # kg/m³ → tonne/mm³
    if params.soft_tissue_law and name.split("@")[0] == "soft_tissue":
        law = load_laws()[params.soft_tissue_law]
        return (f'    <material id="{mid}" name="{name}" type="Ogden">{dens}<k>{law.bulk_Pa * 1e-6:.17g}</k>'
                f"<c1>{2 * law.mu_Pa * 1e-6:.17g}</c1><m1>{law.alpha:.17g}</m1></material>")
    return (f'    <material id="{mid}" name="{name}" type="isotropic elastic">{dens}'
            f"<E>{m.E_Pa * 1e-6:.17g}</E><v>{m.nu:.17g}</v></material>")


def _slabs(sm: StandingModel) -> tuple[np.ndarray, np.ndarray]:
    """The ground slab's and the floor's 8 corners each (mm, the mesh's frame): boxes in the ground's frame, the
    slab's top face (local corners 4–7, normal along the ground normal) the ground plane at rest, the floor below
    it. Returns (16, 3) corners and the slab's top face's 4 local indices."""
    g = sm.model.ground
    R = np.vstack([g.tangents, g.normal])  # rows: the ground's axes
    x = (sm.model.nodes[sm.plantar] - g.pivot_m) @ R.T * 1e3
    t, margin = SLAB_MM
    lo, hi = x[:, :2].min(axis=0) - margin, x[:, :2].max(axis=0) + margin
    xy = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    box = [np.vstack([np.c_[xy, np.full(4, z0)], np.c_[xy, np.full(4, z0 + t)]]) for z0 in (-t, -3 * t)]
    return np.vstack(box) @ R + g.pivot_m * 1e3, np.array([4, 5, 6, 7])


def text(sm: StandingModel, mesh: VolumeMesh, params: StandingParams, profile: str = "", mirrored: bool = False) -> str:
    """The ``.feb`` file's text (see the module docstring); ``mirrored``: every point, vector and cell mirrored
    back (a left foot). Raises :class:`FebioExportError` listing every part of the model FEBio cannot
    represent."""
    problems = refusals(sm, params)
    if problems:
        raise FebioExportError("cannot write an FEBio 4.0 file of this model: " + "; ".join(problems))
    m, g = sm.model, sm.model.ground
    n = len(m.nodes)
    plantar = np.asarray(sm.plantar)
    corners, top = _slabs(sm)

    def P(xyz):  # every point and vector in the patient's frame
        return mirror.points(xyz, mirrored)

    def C(conn, kind):  # and every cell, still positively oriented
        return mirror.cells(conn, kind, mirrored)

    names = sorted(set(sm.groups))
    mat_id = {name: i + 1 for i, name in enumerate(names)}
    ground_id, floor_id = len(names) + 1, len(names) + 2
    k = np.asarray(m.contact.k_N_per_m, float)
    area_m2 = np.asarray(sm.plantar_area_mm2, float) * 1e-6
    eps_Pa_per_m = float(k.sum() / area_m2.sum()) if params.penalty == "paper" else float(np.mean(k / area_m2))
    joint_N_per_mm = JOINT_PENALTY * float(k.sum()) * 1e-3
    meta = {"profile": profile, "units": "mm, N, MPa, s", "penalty": params.penalty,
            "contact_k_N_per_mm": (k * 1e-3).tolist(), "ground_mass_kg": float(g.mass_kg),
            "omega": float(m.constraints.omega), "body_weight_N": float(sm.body_weight_N), "mirrored_x": mirrored}
    lines = ['<?xml version="1.0" encoding="ISO-8859-1"?>', f'<febio_spec version="{SPEC_VERSION}">',
             "<!-- flatfoot-model " + json.dumps(meta, separators=(",", ":")) + " -->",
             '  <Module type="solid"/>', "  <Control>", "    <analysis>STATIC</analysis>",
             f"    <time_steps>{TIME_STEPS}</time_steps>", f"    <step_size>{1 / TIME_STEPS:.17g}</step_size>",
             '    <solver type="solid"><symmetric_stiffness>symmetric</symmetric_stiffness>'
             "<max_refs>25</max_refs><dtol>0.001</dtol><etol>0.01</etol><rtol>0</rtol></solver>",
             "  </Control>", "  <Material>"]
    lines += [_material(mat_id[name], name, sm, params) for name in names]
    lines += [f'    <material id="{i}" name="{name}" type="rigid body"><density>1e-9</density><center_of_mass>'
              f"{_vec(P(g.pivot_m * 1e3))}</center_of_mass></material>"
              for i, name in ((ground_id, "ground"), (floor_id, "floor"))]
    lines += ["  </Material>", "  <Mesh>", '    <Nodes name="foot">']
    lines += [f'      <node id="{i + 1}">{a:.17g},{b:.17g},{c:.17g}</node>'
              for i, (a, b, c) in enumerate(P(mesh.nodes_mm).tolist())]
    lines += ["    </Nodes>", '    <Nodes name="ground">']
    lines += [f'      <node id="{n + i + 1}">{_vec(c)}</node>' for i, c in enumerate(P(corners))]
    lines.append("    </Nodes>")
    eid, domains = 1, []
    for r, region in enumerate(mesh.regions):
        tets = C(mesh.tets[mesh.region == r], "tet4") + 1
        if not len(tets):
            continue
        lines.append(f'    <Elements type="tet4" name="{region}">')
        lines += [f'      <elem id="{eid + i}">{a},{b},{c},{d}</elem>' for i, (a, b, c, d) in enumerate(tets.tolist())]
        lines.append("    </Elements>")
        eid += len(tets)
        domains.append(f'    <SolidDomain name="{region}" mat="{sm.groups[r]}"/>')
    for j, name in enumerate(("ground", "floor")):
        lines += [f'    <Elements type="hex8" name="{name}">',
                  f'      <elem id="{eid + j}">{_ints(C(np.arange(n + 1, n + 9) + 8 * j, "hex8"))}</elem>',
                  "    </Elements>"]
    lines.append(f'    <NodeSet name="fixed">{_ints(m.constraints.dofs[::3] // 3 + 1)}</NodeSet>')
    lines.append(f'    <NodeSet name="plantar">{_ints(plantar + 1)}</NodeSet>')
    tendons = [(name, mesh.node_sets[f"tendon:{name}"]) for name in sm.tendon_forces_N]
    lines += [f'    <NodeSet name="tendon_{name}">{_ints(nodes + 1)}</NodeSet>' for name, nodes in tendons]
    faces = C(plantar[plantar_faces(mesh)], "tri3")  # the mesh's boundary faces, their normals out of the foot
    lines.append('    <Surface name="sole">')
    lines += [f'      <tri3 id="{i + 1}">{a},{b},{c}</tri3>' for i, (a, b, c) in enumerate((faces + 1).tolist())]
    lines += ["    </Surface>", '    <Surface name="ground_top">',
              f'      <quad4 id="1">{_ints(C(n + 1 + top, "quad4"))}</quad4>', "    </Surface>",
              '    <SurfacePair name="sole_on_ground"><primary>sole</primary><secondary>ground_top</secondary>'
              "</SurfacePair>", "  </Mesh>", "  <MeshDomains>"]
    lines += domains + ['    <SolidDomain name="ground" mat="ground"/>', '    <SolidDomain name="floor" mat="floor"/>',
                        "  </MeshDomains>", "  <Boundary>",
                        '    <bc name="shank_cut" node_set="fixed" type="zero displacement">'
                        "<x_dof>1</x_dof><y_dof>1</y_dof><z_dof>1</z_dof></bc>", "  </Boundary>", "  <Rigid>",
                        '    <rigid_bc name="floor_fixed" type="rigid_fixed"><rb>floor</rb>'
                        + "".join(f"<{d}_dof>1</{d}_dof>" for d in ("Rx", "Ry", "Rz", "Ru", "Rv", "Rw"))
                        + "</rigid_bc>",
                        '    <rigid_connector name="ground_guide" type="rigid prismatic joint">'
                        f"<body_a>{ground_id}</body_a><body_b>{floor_id}</body_b><tolerance>0</tolerance>"
                        f"<force_penalty>{joint_N_per_mm:.17g}</force_penalty>"
                        f"<moment_penalty>{joint_N_per_mm * (sm.sole_length_m * 1e3) ** 2:.17g}</moment_penalty>"
                        f"<joint_origin>{_vec(P(g.pivot_m * 1e3))}</joint_origin>"
                        f"<translation_axis>{_vec(P(g.normal))}</translation_axis>"
                        f"<transverse_axis>{_vec(P(g.tangents[0]))}</transverse_axis>"
                        "<prescribed_translation>0</prescribed_translation>"
                        f'<force lc="1">{float(g.force_N):.17g}</force></rigid_connector>',
                        "  </Rigid>", "  <Loads>"]
    f = m.f_ext.reshape(-1, 3)
    for name, nodes in tendons:
        if not (f[nodes] == f[nodes[0]]).all():
            raise FebioExportError(f"tendon '{name}': its nodes carry different forces (the file gives each "
                                   "tendon's nodes one nodal force); a node shared by two tendons?")
        lines.append(f'    <nodal_load name="{name}" type="nodal_force" node_set="tendon_{name}"><relative>0'
                     f'</relative><value lc="1">{_vec(P(f[nodes[0]]))}</value><shell_bottom>0</shell_bottom>'
                     '</nodal_load>')
    lines += ["  </Loads>", "  <Contact>",
              '    <contact name="sole_ground" type="sliding-elastic" surface_pair="sole_on_ground">'
              f"<laugon>0</laugon><penalty>{eps_Pa_per_m * 1e-9:.17g}</penalty><auto_penalty>0</auto_penalty>"
              "<two_pass>0</two_pass><tension>0</tension><fric_coeff>0</fric_coeff><search_tol>0.01</search_tol>"
              "<symmetric_stiffness>1</symmetric_stiffness><tolerance>0.2</tolerance></contact>",
              "  </Contact>", "  <LoadData>",
              '    <load_controller id="1" name="ramp" type="loadcurve"><interpolate>LINEAR</interpolate>'
              "<extend>CONSTANT</extend><points><pt>0,0</pt><pt>1,1</pt></points></load_controller>",
              "  </LoadData>", "  <Output>", '    <plotfile type="febio">']
    lines += [f'      <var type="{v}"/>' for v in ("displacement", "stress", "reaction forces", "contact pressure",
                                                  "contact gap", "contact force")]
    lines += ["    </plotfile>", "  </Output>", "</febio_spec>", ""]
    return "\n".join(lines)


def write(path: str | Path, sm: StandingModel, mesh: VolumeMesh, params: StandingParams, profile: str = "",
          mirrored: bool = False) -> Path:
    """Write the ``.feb`` file (atomically: a failed export leaves no partial file); ``mirrored``: a left foot's,
    mirrored back to the patient's frame (:func:`text`). Returns the path."""
    path = Path(path)
    try:
        content = text(sm, mesh, params, profile, mirrored)
    except FebioExportError as err:
        raise FebioExportError(f"{path}: {err}") from None
    atomic.write_text(path, content)
    return path
