"""Balanced standing on the foot mesh (paper §IV): the model of chapter 3's mesh, its run, and its checks.

The shank is held at its cut (the ``fixed`` nodes, CSM with ω), every tendon pulls its end-face nodes along its
line of action with its Table II force scaled to the body weight, and the rigid ground, pushed up by the body weight,
meets the ``plantar`` nodes through penalty contact (eq. 4, or the area form). No gravity, as in the paper. The
paper does not say how the load was applied; here tendon and ground forces rise smoothly over ``ramp_s`` (a step
load on the block rings for longer than 0.1 s at the paper's c = 100 Pa·s).
SI inside (m, N, kg, s); pressures in kPa.
"""

from __future__ import annotations

import csv
import time
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from flatfoot.fe import assembly, constraints, contact, integrate, loads, nodal_pressure
from flatfoot.fe.materials import Material, load_materials
from flatfoot.io import paths
from flatfoot.mesh.volume import VolumeMesh
from flatfoot.standing import ground as ground_start
from flatfoot.standing import pressure


@dataclass(frozen=True)
class StandingParams:
    """The run's modelling choices (profile parameters); each is one factor of the sensitivity study."""
    body_weight_share: float = 1.0  #: share of the body weight on this foot (the paper: all of it)
    penalty: str = "paper"  #: "paper": k = p_coef·E per node (eq. 4); "area": pressure k_p·δ × tributary area
    #: where the ground starts: "bone_landmarks" (the paper: chapter 1's plantar frame) or "skin_sole" (the rest
    #: plane of the skin's sole under the shank's axis, :mod:`flatfoot.standing.ground`)
    ground_start: str = "bone_landmarks"
    ground_rotates: bool = False  #: the ground also rotates about the shank's axis (force *and* moment balance)
    #: the soft tissue's element: "tet4" (the paper's linear tet) or "nodal_pressure_tet4" (locking-free,
    #: :mod:`flatfoot.fe.nodal_pressure`)
    soft_tissue_element: str = "tet4"
    #: the soft tissue's law: "" the paper's linear Table I material (small strain, eqs. 1–2), or a law of
    #: ``data/hyperelastic_laws.csv`` (large deformation, static: :mod:`flatfoot.standing.physiological`)
    soft_tissue_law: str = ""
    #: the hyperelastic static solve's load increments from its displacement-controlled start (most of the body
    #: weight) to the full push (halved where one does not converge)
    load_steps: int = 1
    newton_tol: float = 1e-8  #: its Newton tolerance: ‖residual‖ over the load's scale
    #: the joints of ``data/anatomy/joints.csv`` opened (:mod:`flatfoot.mesh.joints`): the bones meet in
    #: frictionless contact across a cartilage layer (:mod:`flatfoot.fe.articulation`) instead of being bonded through
    #: the soft tissue in their gaps; static (:mod:`flatfoot.standing.physiological`)
    articulated: bool = False
    joint_max_gap_mm: float = 3.0  #: articular faces: bone faces within this of the other bone's
    joint_penalty_Pa_per_m: float = 1e11  #: the joints' contact pressure per penetration (1 MPa at 10 µm)
    p_coef: float = 0.1  #: eq. 4's coefficient (SI, see contact.py)
    area_penalty_Pa_per_m: float = 0.0  #: k_p of the area form; 0: the paper's k spread over the mean area
    omega: float = 1000.0  #: CSM ω (s⁻¹)
    damping_scale: float = 1.0  #: multiplies every material's viscous modulus c
    soft_tissue_stiffness_scale: float = 1.0  #: multiplies the soft tissue's E (and so eq. 4's penalty)
    consistent_mass: bool = True  #: consistent (True) or lumped (False) inertia
    dt_s: float = 2e-3  #: time step of the implicit scheme
    t_end_s: float = 0.1  #: the paper's 0.1 s
    ramp_s: float = 0.05  #: tendon and ground forces rise smoothly over this time (our choice: the paper gives none)
    ground_mass_kg: float = 1.0  #: the block's mass (a numerical parameter: the paper gives none)
    #: (group, factor) pairs: each group of ``data/anatomy/arch_stabilisers.csv`` gets its E times the factor
    stabiliser_stiffness: tuple[tuple[str, float], ...] = ()
    #: (tendon, factor) pairs: that tendon's force times the factor (e.g. a weak tibialis posterior)
    tendon_force_scale: tuple[tuple[str, float], ...] = ()


@dataclass
class StandingModel:
    model: integrate.Model
    body_weight_N: float  #: the force on this foot (body weight × share)
    tendon_forces_N: dict[str, float]
    plantar: np.ndarray  #: plantar (contact candidate) node ids
    plantar_area_mm2: np.ndarray
    materials: dict[str, Material]  #: by stiffness group (:func:`stiffness_groups`)
    partial: assembly.PartialMatrices | None  #: None for a static model assembled directly
    groups: list[str]  #: stiffness group per region
    pivot_m: np.ndarray  #: where the ground's push acts: on the shank's axis (m)
    up: np.ndarray  #: chapter 1's bone-landmark up direction (the ground's start normal may differ)
    sole_length_m: float  #: the plantar nodes' extent along the foot, the moment arm that scales moment balance
    #: a rotating ground's static equilibrium at its settled orientation (:func:`settle_orientation`), else None
    static_state: integrate.State | None = None


def build(mesh: VolumeMesh, tendons: dict[str, dict], body_weight_N: float, up: np.ndarray,
          params: StandingParams | None = None, partial: assembly.PartialMatrices | None = None,
          static: bool = False) -> StandingModel:
    """The integrator's model of the mesh: K_ela, K_vis, M from the per-material partial matrices (eqs. 1–2),
    CSM constraints on the fixed nodes, tendon forces (``tendons``: chapter 2's ``tendons.json``, forces at the
    chapter's body weight, scaled here by ``body_weight_share``), penalty contact on the plantar nodes and the
    ground pushed along ``up`` by the body weight. ``partial``: the mesh's per-material matrices, when a study
    builds several models of one mesh (they depend on the mesh only). ``static``: a model for
    :func:`integrate.static_equilibrium` only, without K_vis and M (zero matrices; a dynamic run refuses it), its
    K_ela assembled in one pass (:func:`assembly.stiffness`) unless ``partial`` is given."""
    p = params or StandingParams()
    _check_choices(p)
    if p.soft_tissue_law and not static:
        raise ValueError(f"standing.soft_tissue_law = {p.soft_tissue_law!r}: the hyperelastic soft tissue has a static "
                         "equilibrium only (flatfoot.standing.physiological), no 0.1 s dynamics yet; build it with "
                         "static=True, or run the profile through flatfoot.standing.run")
    if p.articulated and not static:
        raise ValueError("standing.articulated = true: the articulated joints have a static equilibrium only "
                         "(flatfoot.standing.physiological), no 0.1 s dynamics yet; build it with static=True, or run "
                         "the profile through flatfoot.standing.run")
    mats = {n: m.scaled(stiffness=p.soft_tissue_stiffness_scale if n == "soft_tissue" else 1.0,
                        viscosity=p.damping_scale) for n, m in load_materials().items()}
    missing = sorted(set(mesh.materials) - set(mats))
    if missing:
        raise ValueError(f"materials {missing} of the mesh are not in data/materials.csv")
    group = stiffness_groups(mesh)  # per region: its material, or 'material@group' for an arch stabiliser
    names = sorted(set(group))
    code = np.array([names.index(g) for g in group])[mesh.region]
    nodes = mesh.nodes_m
    # a static model on its own is assembled directly; otherwise the partial matrices serve every later model
    nodal = tuple(n for n in names if n.split("@")[0] == "soft_tissue") \
        if p.soft_tissue_element == "nodal_pressure_tet4" else ()
    P = partial
    if P is None and (nodal or not static):  # a static model of linear tets is assembled directly below
        P = assembly.assemble_partial(nodes, mesh.tets, code, names)
    if P is not None and P.names != names:
        raise ValueError(f"the partial matrices are of the groups {P.names}, the mesh's are {names}")
    if P is not None and set(P.theta_correction) != set(nodal):  # this element's corrections on a copy (shared
        # matrices of the other element: a study of the element re-uses the rest of the assembly)
        kept = {n: c for n, c in P.theta_correction.items() if n in nodal}
        P = nodal_pressure.attach(replace(P, theta_correction=kept), nodes, mesh.tets, code,
                                  tuple(n for n in nodal if n not in kept))
    scale = dict(p.stabiliser_stiffness)
    unknown = sorted(set(scale) - {g.split("@")[1] for g in names if "@" in g})
    if unknown:
        raise ValueError(f"stabiliser groups {unknown} are not in this mesh (data/anatomy/arch_stabilisers.csv)")
    used = {n: mats[n.split("@")[0]].scaled(stiffness=scale.get(n.split("@")[1], 1.0)) if "@" in n else mats[n]
            for n in names}
    K = P.K_ela(used) if P is not None else assembly.stiffness(
        nodes, mesh.tets, np.array([used[n].lam for n in names])[code], np.array([used[n].mu for n in names])[code])
    if static:
        M = C = sp.csr_matrix((3 * len(nodes), 3 * len(nodes)))
    else:
        M = P.M(used) if p.consistent_mass else P.lumped_mass(used)
        C = P.K_vis(used)
    fixed = mesh.node_sets["fixed"]
    cons = constraints.fixed_nodes(fixed, p.omega)
    forces = {}
    tendon_loads = []
    pull = dict(p.tendon_force_scale)
    if set(pull) - set(tendons):
        raise ValueError(f"tendon_force_scale names {sorted(set(pull) - set(tendons))}, not tendons of this model")
    for name, t in tendons.items():
        f = float(t["force_N"] or 0.0) * p.body_weight_share * pull.get(name, 1.0)
        forces[name] = f
        tendon_loads.append(loads.TendonLoad(name, mesh.node_sets[f"tendon:{name}"], np.asarray(t["direction"]), f))
    f_ext = loads.tendon_load_vector(len(nodes), tendon_loads)
    plantar, area = mesh.node_sets["plantar"], mesh.plantar_area_mm2
    E = mats["soft_tissue"].E_Pa
    if p.penalty == "paper":
        pc = contact.paper_penalty(plantar, p.p_coef, E)
    else:
        k_p = p.area_penalty_Pa_per_m or p.p_coef * E / (area.mean() * 1e-6)
        pc = contact.area_penalty(plantar, area * 1e-6, k_p)
    weight = body_weight_N * p.body_weight_share
    up = np.asarray(up, float) / np.linalg.norm(up)
    axis_mm = ground_start.shank_axis_point_mm(mesh.nodes_mm, fixed)
    normal = up if p.ground_start == "bone_landmarks" else \
        ground_start.rest_plane(mesh.nodes_mm[plantar], up, axis_mm).normal
    ground = _ground_at(contact.Ground(force_N=weight, mass_kg=p.ground_mass_kg, normal=normal,
                                       rotates=p.ground_rotates), nodes[plantar], axis_mm * 1e-3, up)
    model = integrate.Model(nodes, K, C, M, cons, f_ext, pc, ground, ramp_s=p.ramp_s)
    settled = None
    if p.ground_rotates:
        model, settled = settle_orientation(model, axis_mm * 1e-3, up, state=static)
        ground = model.ground
    inplane = (nodes[plantar] - ground.pivot_m) @ ground.tangents.T
    extent = float(np.ptp(inplane @ np.linalg.svd(inplane - inplane.mean(axis=0))[2][0]))
    return StandingModel(model, weight, forces, plantar, area, used, P, group, ground.pivot_m, up, extent, settled)


def _ground_at(g: contact.Ground, candidates_m: np.ndarray, axis_point_m: np.ndarray, up: np.ndarray
               ) -> contact.Ground:
    """``g`` with its pivot where the shank's axis meets its start plane (touching the lowest candidate)."""
    lowest = float((candidates_m @ g.normal).min())
    return replace(g, pivot_m=ground_start.load_point(axis_point_m, up, g.normal, lowest))


def settle_orientation(model: integrate.Model, axis_point_m: np.ndarray, up: np.ndarray, tol_deg: float = 0.05,
                       max_iter: int = 12, state: bool = True) -> tuple[integrate.Model, integrate.State | None]:
    """``model`` with its rotating ground's start normal turned to the orientation of its static equilibrium.

    The ground's rotations are linearised (small angles about its start normal, :mod:`flatfoot.fe.contact`), so a
    start far from the balanced orientation carries a first-order error (the contact forces stay along the start
    normal). Each iteration solves the static equilibrium, turns the normal by the rotation found and solves again,
    until the rotation found is under ``tol_deg``; the run then starts there and rotates only by what the dynamics
    add. Returns the model and its static equilibrium there. With ``state`` False (a dynamic run, which rotates on
    from there and reports its own rotation) one turn is made without the solve that would confirm it, and the
    state is None. Raises RuntimeError if it does not settle in ``max_iter`` solves."""
    factor = integrate.stiffness_factor(model)  # K and the constraints stay: only the ground turns
    for _ in range(max_iter):
        st = integrate.static_equilibrium(model, factor=factor)
        if st.ground_tilt_deg() < tol_deg:
            return model, st
        g = replace(model.ground, normal=model.ground.turned_normal(st.ground_tilt))
        model = replace(model, ground=_ground_at(g, model.nodes[model.contact.nodes], axis_point_m, up))
        if not state:
            return model, None
    raise RuntimeError(f"the rotating ground did not settle in {max_iter} static solves (last rotation "
                       f"{st.ground_tilt_deg():.2f}°): check that the shank's axis passes under the sole")


CHOICES = {"penalty": ("paper", "area"), "ground_start": ("bone_landmarks", "skin_sole"),
           "soft_tissue_element": ("tet4", "nodal_pressure_tet4")}


def _check_choices(p: StandingParams) -> None:
    for name, allowed in CHOICES.items():
        if getattr(p, name) not in allowed:
            raise ValueError(f"standing.{name} must be one of {', '.join(allowed)}; got {getattr(p, name)!r}")


def stiffness_groups(mesh: VolumeMesh, path=None) -> list[str]:
    """Per region of ``mesh``: its material name, or ``<material>@<group>`` for a structure listed in
    ``data/anatomy/arch_stabilisers.csv``, so that each group has partial matrices of its own and its stiffness
    can be scaled by re-weighting them (eq. 1) without assembling again."""
    with open(path or paths.DATA / "anatomy" / "arch_stabilisers.csv", newline="") as fh:
        of = {r["structure"]: r["group"] for r in csv.DictReader(fh)}
    return [f"{m}@{of[r]}" if r in of else m for r, m in zip(mesh.regions, mesh.materials)]


def checks(sm: StandingModel, state: integrate.State, history: integrate.History | None = None) -> dict:
    """The physics that must hold at the end: contact force = body weight; the shank's reaction balances the
    ground force plus the tendon pulls (along the ground normal and in full); no NaN; kinetic energy decays."""
    m = sm.model
    n = m.ground.normal
    contact_N = float(state.contact_f.sum())
    reaction = state.reaction_forces(m.constraints, len(m.nodes)).sum(axis=0)  # force on the foot from the shank
    tendon = m.f_ext.reshape(-1, 3).sum(axis=0)
    ground = contact_N * n
    residual = reaction + tendon + ground  # Newton: zero in equilibrium
    scale = sm.body_weight_N + sum(abs(f) for f in sm.tendon_forces_N.values())
    # moment about the pivot, of the contact forces at the deformed nodes, over the push times the sole's length:
    # a rotating ground carries none; the paper's translating ground holds whatever the foot's balance needs
    x = m.nodes[sm.plantar] + state.u.reshape(-1, 3)[sm.plantar] - sm.pivot_m
    moment = np.cross(x, state.contact_f[:, None] * n).sum(axis=0)
    tilted = m.ground.turned_normal(state.ground_tilt)
    out = {"contact_force_N": contact_N, "body_weight_N": sm.body_weight_N,
           "force_balance_error_pct": 100 * abs(contact_N - sm.body_weight_N) / sm.body_weight_N,
           "moment_balance_error_pct": 100 * float(np.linalg.norm(moment)) / (sm.body_weight_N * sm.sole_length_m),
           "ground_tilt_deg": float(np.degrees(np.arccos(np.clip(tilted @ sm.up, -1.0, 1.0)))),
           "ground_rotation_deg": state.ground_tilt_deg(),
           "reaction_balance_error_pct": 100 * float(np.linalg.norm(residual)) / scale,
           "reaction_normal_N": float(reaction @ n), "finite": bool(np.isfinite(state.u).all())}
    if history is not None:
        kin = history["kinetic_J"]
        half = len(kin) // 2
        out["kinetic_decays"] = bool(kin[-1] <= kin[half:].max() and kin[-1] < 0.5 * kin.max() + 1e-300)
    return out


def plantar_result(sm: StandingModel, state: integrate.State, axes_long: np.ndarray, sensor_pitch_mm: float = 5.0):
    """Pressure figures of the end state: nodal pressure (kPa) per plantar node, the summary, region loads, arch
    index and the sensor grid (in the deformed positions' ground coordinates, mm)."""
    m = sm.model
    f = state.contact_f
    x_mm = (m.nodes[sm.plantar] + state.u.reshape(-1, 3)[sm.plantar]) * 1e3
    axis = pressure.foot_axis(x_mm, axes_long, m.ground.normal)
    s, v = axis.s(x_mm), axis.v(x_mm)
    summ = pressure.contact_summary(f, sm.plantar_area_mm2)
    regions = pressure.region_loads(s, f, sm.plantar_area_mm2)
    on = f > 0
    ai = pressure.arch_index(s[on], sm.plantar_area_mm2[on]) if on.any() else float("nan")
    grid = pressure.sensor_grid(s * axis.length_mm, v, f, sensor_pitch_mm, sm.plantar_area_mm2)
    return {"p_kPa": pressure.nodal_pressure_kPa(f, sm.plantar_area_mm2), "force_N": f, "s": s, "v_mm": v,
            "axis": axis, "summary": summ, "regions": regions, "arch_index": ai, "grid": grid,
            "medial_forefoot_share_pct": pressure.medial_share(s, v, f, "forefoot")}


def ground_height_mm(sm: StandingModel, state: integrate.State, origin_mm: np.ndarray) -> float:
    """Height of the ground's surface in ``state`` above the point ``origin_mm`` (e.g. the foot frame's origin),
    along the ground normal (mm); at rest the ground touches the lowest plantar node."""
    return float(state.ground_z * 1e3 - np.asarray(origin_mm, float) @ sm.model.ground.normal)


def key_figures(c: dict, res: dict) -> dict:
    """The run's figures under their summary.json names: ``c`` from :func:`checks`, ``res`` from
    :func:`plantar_result`."""
    s, regions = res["summary"], res["regions"]
    out = {"peak_pressure_kPa": s["peak_pressure_kPa"], "mean_pressure_kPa": s["mean_pressure_kPa"],
           "contact_area_cm2": s["contact_area_cm2"], "n_contact_nodes": s["n_contact_nodes"],
           "contact_force_N": c["contact_force_N"], "body_weight_N": c["body_weight_N"],
           "force_balance_error_pct": c["force_balance_error_pct"],
           "reaction_balance_error_pct": c["reaction_balance_error_pct"],
           "moment_balance_error_pct": c["moment_balance_error_pct"], "ground_tilt_deg": c["ground_tilt_deg"],
           "ground_rotation_deg": c["ground_rotation_deg"]}
    out.update({f"{k}_share_pct": float(v["share_pct"]) for k, v in regions.items()})
    total = float(np.sum(res["force_N"]))
    out.update(arch_index=res["arch_index"], sensor_peak_pressure_kPa=float(res["grid"].pressure_kPa.max()),
               # the sensors' forces summed against the contact force: the emulation shares, never adds or loses
               sensor_force_error_pct=100 * abs(float(res["grid"].force_N.sum()) - total) / total if total else 0.0)
    return out


def run(mesh: VolumeMesh, tendons: dict[str, dict], body_weight_N: float, axes_long: np.ndarray, up: np.ndarray,
        params: StandingParams | None = None, partial: assembly.PartialMatrices | None = None,
        static: bool = False, sensor_pitch_mm: float = 5.0,
        steppers: integrate.StepperCache | None = None) -> dict:
    """One standing run (``static``: the static equilibrium instead) reduced to its :func:`key_figures`, with
    ``run_time_s`` and, for a dynamic run, ``kinetic_decays``: one row of a convergence or sensitivity study.
    ``steppers``: a cache shared by the study's runs, so runs with the same step matrix factorise it once. The
    linear model's run; :func:`flatfoot.standing.runner.run` (exported as ``flatfoot.standing.run``) also takes a
    profile with a ``soft_tissue_law``."""
    p = params or StandingParams()
    if p.soft_tissue_law or p.articulated:
        raise ValueError(f"standing.soft_tissue_law = {p.soft_tissue_law!r}, articulated = {p.articulated}: run it "
                         "with flatfoot.standing.run (flatfoot.standing.runner), which solves the static equilibrium "
                         "of hyperelastic tissue or articulated joints")
    t0 = time.perf_counter()
    sm = build(mesh, tendons, body_weight_N, up, p, partial, static=static)
    if static:
        state, hist = sm.static_state or integrate.static_equilibrium(sm.model), None
    else:
        stepper = steppers.get(sm.model, p.dt_s) if steppers is not None else None
        state, hist, _ = integrate.simulate(sm.model, p.dt_s, p.t_end_s, progress=False, stepper=stepper)
    c = checks(sm, state, hist)
    out = key_figures(c, plantar_result(sm, state, axes_long, sensor_pitch_mm))
    out["run_time_s"] = time.perf_counter() - t0
    if hist is not None:
        out["kinetic_decays"] = c["kinetic_decays"]
    return out


def lame_of_tets(sm: StandingModel, mesh: VolumeMesh) -> tuple[np.ndarray, np.ndarray]:
    """Each tet's Lamé constants (λ, μ) (Pa) from its region's stiffness group (stabiliser scales included)."""
    lam = np.array([sm.materials[g].lam for g in sm.groups])[mesh.region]
    mu = np.array([sm.materials[g].mu for g in sm.groups])[mesh.region]
    return lam, mu


def element_stress(sm: StandingModel, mesh: VolumeMesh, u: np.ndarray) -> dict[str, np.ndarray]:
    """Per tet: the linear-elastic stress σ = λ tr(ε) I + 2μ ε of the displacement ``u`` (Pa), as von Mises and
    minimum principal stress (compression negative), and the volumetric strain."""
    G, _ = assembly.tet_geometry(sm.model.nodes, mesh.tets)
    U = u.reshape(-1, 3)[mesh.tets]  # (ne, 4, 3)
    grad = np.einsum("eai,eaj->eij", U, G)  # ∂u_i/∂x_j
    eps = 0.5 * (grad + grad.transpose(0, 2, 1))
    lam, mu = lame_of_tets(sm, mesh)
    tr = np.trace(eps, axis1=1, axis2=2)
    sigma = lam[:, None, None] * tr[:, None, None] * np.eye(3) + 2 * mu[:, None, None] * eps
    dev = sigma - np.trace(sigma, axis1=1, axis2=2)[:, None, None] * np.eye(3) / 3
    return {"von_mises_Pa": np.sqrt(1.5 * np.einsum("eij,eij->e", dev, dev)),
            "min_principal_Pa": np.linalg.eigvalsh(sigma)[:, 0], "volumetric_strain": tr}
