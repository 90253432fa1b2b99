"""Standing with large-deformation hyperelastic soft tissue or articulated joints: the static equilibrium by load
stepping.

With ``standing.articulated`` the joints of ``data/anatomy/joints.csv`` are first opened in the mesh
(:func:`flatfoot.mesh.joints.articulate`) and the body gets their frictionless contact
(:class:`flatfoot.fe.articulation.ContactBody`); its tissue is then the linear one (:class:`LinearBody`, the
profile's element) or the law's. The rest of this docstring is the hyperelastic case's, and holds for both.

The same foot, loads and contact as :func:`flatfoot.standing.model.build` (tendon forces on their end faces, the
shank cut held, penalty contact with a rigid ground pushed by the body weight), with the soft tissue's elements
total-Lagrangian and hyperelastic (``standing.soft_tissue_law``, a law of ``data/hyperelastic_laws.csv``; the
element of ``standing.soft_tissue_element``) and the bones, ligaments, tendons and fascia kept linear (small
strain, Table I): they strain far less than the pad under them. The equilibrium is found by Newton's method with
line search (:mod:`flatfoot.fe.newton`) over load increments that start at 1/``load_steps`` of the body weight and
double as they converge (the pad is soft at rest and stiffens as it compresses), the ground only translating; a
rotating ground is then released at the full load, and, as for the linear model
(:func:`flatfoot.standing.model.settle_orientation`), its start normal is turned by the rotation found and the
equilibrium solved again until the rotation is under ``tol_deg``. No dynamics: this is the static reference.
SI inside; pressures in kPa, lengths in mm at the boundary.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from flatfoot.fe import assembly, integrate, newton
from flatfoot.fe.articulation import ContactBody, Interface, LinearBody
from flatfoot.fe.hyperelastic import load_laws
from flatfoot.fe.large_strain import Body
from flatfoot.mesh import joints as joint_mesh
from flatfoot.mesh.volume import VolumeMesh
from flatfoot.standing import kinematics
from flatfoot.standing import model as standing_model
from flatfoot.standing.model import StandingModel, StandingParams

#: no node moves more than this in one Newton iteration (a numerical safeguard: from rest the pad's tangent is
#: tens of times softer than the loaded pad's, and the full step would overshoot by as much)
MAX_STEP_M = 1e-3


def body_of(mesh: VolumeMesh, sm: StandingModel, law_name: str, element: str) -> Body:
    """The large-deformation body of ``mesh``: its soft tissue with the law ``law_name``, the rest as ``K_lin``
    (eq. 1 with the model's materials, stabiliser scales included)."""
    laws = load_laws()
    if law_name not in laws:
        raise ValueError(f"standing.soft_tissue_law {law_name!r} is not in data/hyperelastic_laws.csv "
                         f"(its laws: {', '.join(laws)})")
    soft_region = np.array([g.split("@")[0] == "soft_tissue" for g in sm.groups])
    soft = soft_region[mesh.region]
    lam, mu = standing_model.lame_of_tets(sm, mesh)
    nodes = mesh.nodes_m
    K_lin = assembly.stiffness(nodes, mesh.tets[~soft], lam[~soft], mu[~soft])
    return Body(nodes, mesh.tets[soft], np.zeros(int(soft.sum()), int), [laws[law_name]], element, K_lin)


def heel_pad(mesh: VolumeMesh, sm: StandingModel, u: np.ndarray, normal: np.ndarray) -> dict:
    """The heel pad under the calcaneus: its thickness along ``normal`` from the calcaneus's lowest node to the
    contact candidate nearest below it, unloaded and under ``u`` (mm), and its compression (%). NaN without a
    region named calcaneus."""
    if "calcaneus" not in mesh.regions:
        return dict.fromkeys(("heel_pad_mm", "heel_pad_loaded_mm", "heel_pad_compression_pct"), float("nan"))
    X = mesh.nodes_m
    calc = np.unique(mesh.tets[mesh.region == mesh.regions.index("calcaneus")])
    c = calc[np.argmin(X[calc] @ normal)]
    d = X[sm.plantar] - X[c]
    inplane = d - np.outer(d @ normal, normal)
    s = sm.plantar[np.argmin(np.linalg.norm(inplane, axis=1))]
    x = X + u.reshape(-1, 3)
    t0, t1 = float((X[c] - X[s]) @ normal), float((x[c] - x[s]) @ normal)
    return {"heel_pad_mm": 1e3 * t0, "heel_pad_loaded_mm": 1e3 * t1, "heel_pad_compression_pct": 100 * (1 - t1 / t0)}


def solve(mesh: VolumeMesh, tendons: dict[str, dict], body_weight_N: float, up: np.ndarray,
          params: StandingParams, tol_deg: float = 0.05, max_turns: int = 8, log=None):
    """The static equilibrium (module docstring), as a :class:`Solved`."""
    p = params
    if not p.soft_tissue_law and not p.articulated:
        raise ValueError("standing.soft_tissue_law is empty and articulated false: this profile is the linear bonded "
                         "model (use flatfoot.standing.run); name a law of data/hyperelastic_laws.csv or open the "
                         "joints")
    t0 = time.perf_counter()
    joints = []
    if p.articulated:
        mesh, joints = joint_mesh.articulate(mesh, p.joint_max_gap_mm)
    # the linear model's loads, contact and ground, and its K the body's for linear tissue (with a law its own K
    # is not used, so it is built of plain tets)
    linear = not p.soft_tissue_law
    sm = standing_model.build(mesh, tendons, body_weight_N, up, replace(p, ground_rotates=False) if linear else
                              replace(p, ground_rotates=False, soft_tissue_element="tet4"), static=True)
    body = LinearBody(mesh.nodes_m, sm.model.K) if linear else body_of(mesh, sm, p.soft_tissue_law,
                                                                      p.soft_tissue_element)
    if joints:
        body = ContactBody(body, [Interface(j.name, j.slave_faces, j.master_faces, p.joint_penalty_Pa_per_m)
                                  for j in joints])
    m = sm.model
    dofs = m.constraints.dofs

    def problem(ground):
        return newton.StaticProblem(body, m.f_ext, dofs, None, m.contact, ground)

    g = m.ground
    results = [newton.solve(problem(g), steps=p.load_steps, tol=p.newton_tol, log=log, max_step_m=MAX_STEP_M)]
    if not p.ground_rotates:
        return _finish(sm, g, results, t0, mesh, joints, body)
    g = replace(g, rotates=True)
    q = np.r_[results[-1].q[0], 0.0, 0.0]
    for turn in range(max_turns):
        if log:
            log(f"the ground free to rotate (turn {turn + 1}): equilibrium at the full load")
        res = newton.solve(problem(g), steps=1, tol=p.newton_tol, u0=results[-1].u, q0=q, start_load=1.0, log=log,
                           max_step_m=MAX_STEP_M)
        results.append(res)
        tilt = res.q[1:]
        if np.degrees(np.arctan(np.linalg.norm(tilt))) < tol_deg:
            break
        n_new = g.turned_normal(tilt)
        on_plane = g.pivot_m + (res.q[0] - g.pivot_m @ g.normal) * g.normal  # the tilted plane at the pivot
        g = replace(g, normal=n_new)
        q = np.r_[n_new @ on_plane, 0.0, 0.0]
    else:
        raise newton.NotConverged(f"the rotating ground did not settle in {max_turns} turns (last rotation "
                                  f"{np.degrees(np.arctan(np.linalg.norm(tilt))):.2f}°)")
    return _finish(sm, g, results, t0, mesh, joints, body)


@dataclass
class Solved:
    """A static Newton standing: the model with the ground as it ended, the state, the Newton results in order,
    the run time, the mesh solved (articulated: with its joints opened), the joints and the body."""
    sm: StandingModel
    state: integrate.State
    results: list
    run_time_s: float
    mesh: VolumeMesh
    joints: list
    body: object

    def joint_forces_N(self) -> dict[str, float]:
        """Each opened joint's total contact force (N)."""
        if not self.joints:
            return {}
        return {k: float(v.sum()) for k, v in self.body.forces(self.state.u).items()}


def _finish(sm: StandingModel, g, results: list, t0: float, mesh: VolumeMesh, joints: list, body) -> Solved:
    res = results[-1]
    sm = replace(sm, model=replace(sm.model, ground=g))
    state = integrate.State(0.0, res.u, np.zeros_like(res.u), ground_z=float(res.q[0]), ground_tilt=res.q[1:],
                            contact_f=res.contact_f, reactions=res.reactions)
    return Solved(sm, state, results, time.perf_counter() - t0, mesh, joints, body)


def run(mesh: VolumeMesh, tendons: dict[str, dict], body_weight_N: float, axes_long: np.ndarray, up: np.ndarray,
        params: StandingParams, sensor_pitch_mm: float = 5.0, log=None) -> tuple[dict, dict]:
    """One physiological standing reduced to its figures: :func:`flatfoot.standing.model.key_figures` plus the
    Newton iterations, the last relative residual, the heel pad, the run time. Returns (figures, details:
    ``sm``, ``state``, ``result`` (:func:`plantar_result`), ``newton`` (the results))."""
    sol = solve(mesh, tendons, body_weight_N, up, params, log=log)
    sm, state, results = sol.sm, sol.state, sol.results
    c = standing_model.checks(sm, state)
    res = standing_model.plantar_result(sm, state, axes_long, sensor_pitch_mm)
    out = standing_model.key_figures(c, res)
    out.update(heel_pad(sol.mesh, sm, state.u, sm.model.ground.turned_normal(state.ground_tilt)))
    out.update(newton_iterations=int(sum(r.iterations for r in results)), newton_residual_rel=results[-1].residual_rel,
               load_steps=int(results[0].load_steps), run_time_s=sol.run_time_s)
    if params.articulated:
        out.update(kinematics.figures(sol.mesh, state.u, up), n_articulations=len(sol.joints))
    return out, {"sm": sm, "state": state, "result": res, "newton": results, "checks": c, "solved": sol}
