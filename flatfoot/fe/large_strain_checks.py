"""Verification of the large-deformation solid (:mod:`flatfoot.fe.large_strain`, :mod:`flatfoot.fe.newton`): the
cases the tests assert and chapter 4 shows, each against an independent answer.

* :func:`uniaxial` — a cube compressed to 40 % between frictionless platens (symmetry planes x = 0, y = 0, z = 0,
  the top face pushed down): force–displacement against FElupe on the same mesh, and against the homogeneous
  solution (the lateral stretch that leaves the sides free of stress, found by root-finding on our law).
* :func:`confined` — the same cube with its sides held (confined compression, J falls): against FElupe and the
  homogeneous solution P_zz = λ S_zz(diag(1, 1, λ)).
* :func:`indentation` — a block with a domed underside, held at its top, pushed onto a rigid plane (penalty per
  node, frictionless): the contact force as the plane rises, against FElupe's ``ContactRigidPlane``.
* :func:`patch_test` — an irregular mesh whose boundary nodes follow x = F X for a large F (stretch, shear,
  compression); the free interior nodes must land on F X, and the reactions must equal the boundary tractions.

Meshes in metres, forces in N. Each returns plain numbers and arrays.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from flatfoot.fe import newton
from flatfoot.fe.contact import Ground, PenaltyContact
from flatfoot.fe.hyperelastic import HyperelasticLaw, stress_tangent
from flatfoot.fe.large_strain import Body
from flatfoot.fe.reference_meshes import box_mesh
from flatfoot.interfaces import felupe as felupe_run

EDGE_M = 0.01  #: the cube's edge (10 mm, about a heel pad's thickness)


def _cube(cells: int):
    m = box_mesh((EDGE_M,) * 3, (cells,) * 3)
    X = m.nodes
    on = {name: np.flatnonzero(np.isclose(X[:, k], v)) for name, k, v in
          (("x0", 0, 0), ("y0", 1, 0), ("x1", 0, EDGE_M), ("y1", 1, EDGE_M), ("bottom", 2, 0), ("top", 2, EDGE_M))}
    return m, on


def _homogeneous_P_zz(law: HyperelasticLaw, lam_z: float, lam_t: float) -> tuple[float, float]:
    """(P_xx, P_zz) of F = diag(λ_t, λ_t, λ_z) (Pa)."""
    F = np.diag([lam_t, lam_t, lam_z])[None]
    S, _ = stress_tangent(F.transpose(0, 2, 1) @ F, np.linalg.det(F), law, tangent=False)
    return float(lam_t * S[0, 0, 0]), float(lam_z * S[0, 2, 2])


def _compression(law: HyperelasticLaw, strain: float, cells: int, steps: int, element: str, confined: bool,
                 with_felupe: bool) -> dict:
    m, on = _cube(cells)
    held = [3 * on["x0"], 3 * on["y0"] + 1, 3 * on["bottom"] + 2]
    if confined:
        held += [3 * on["x1"], 3 * on["y1"] + 1]
    held = np.unique(np.concatenate(held))
    top = 3 * on["top"] + 2
    fd = np.r_[held, top]
    fv = np.r_[np.zeros(len(held)), np.full(len(top), -strain * EDGE_M)]
    body = Body(m.nodes, m.tets, np.zeros(len(m.tets), int), [law], element)
    res = newton.solve(newton.StaticProblem(body, fixed_dofs=fd, fixed_values=fv), steps=steps, adapt=False)
    ours = -np.array([c["reactions"][-len(top):].sum() for c in res.curve])  # the push on the top face (N)
    lam_z = 1.0 - strain * np.arange(1, steps + 1) / steps
    exact = []
    for lz in lam_z:
        lt = 1.0 if confined else brentq(lambda t: _homogeneous_P_zz(law, lz, t)[0], 0.5, 3.0, xtol=1e-14)
        exact.append(-_homogeneous_P_zz(law, lz, lt)[1] * EDGE_M ** 2)
    out = {"compression_pct": 100 * (1 - lam_z), "force_N": ours, "exact_N": np.array(exact),
           "newton_iterations": res.iterations, "exact_max_rel_diff": _rel(ours, exact)}
    if with_felupe:
        theirs = felupe_run.solve_static(m.nodes, m.tets, law, fd, fv, steps)
        out["felupe_N"] = -theirs["reactions"][:, -len(top):].sum(axis=1)
        out["felupe_max_rel_diff"] = _rel(ours, out["felupe_N"])
    return out


def _rel(a, b) -> float:
    """Largest difference over the curve, relative to the curve's largest magnitude."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max() / np.abs(b).max())


def uniaxial(law: HyperelasticLaw, strain: float = 0.4, cells: int = 3, steps: int = 8, element: str = "tet4",
             with_felupe: bool = True) -> dict:
    """Unconfined compression to ``strain`` (module docstring): curves and their largest relative differences."""
    return _compression(law, strain, cells, steps, element, False, with_felupe)


def confined(law: HyperelasticLaw, strain: float = 0.1, cells: int = 3, steps: int = 5, element: str = "tet4",
             with_felupe: bool = True) -> dict:
    """Confined compression to ``strain`` (module docstring)."""
    return _compression(law, strain, cells, steps, element, True, with_felupe)


def domed_block(cells: tuple[int, int, int] = (4, 4, 3), dome_m: float = 0.002):
    """A block EDGE_M on a side whose underside is a paraboloid ``dome_m`` deep (lowest at its centre), as (mesh
    nodes, tets, bottom node ids, top node ids)."""
    m = box_mesh((EDGE_M,) * 3, cells)
    X = m.nodes.copy()
    r2 = ((X[:, 0] - EDGE_M / 2) ** 2 + (X[:, 1] - EDGE_M / 2) ** 2) / (EDGE_M / 2) ** 2 / 2
    X[:, 2] += (1 - X[:, 2] / EDGE_M) * dome_m * r2
    return X, m.tets, np.flatnonzero(np.isclose(m.nodes[:, 2], 0)), np.flatnonzero(np.isclose(m.nodes[:, 2], EDGE_M))


def indentation(law: HyperelasticLaw, rise_m: float = 0.003, steps: int = 6, k_N_per_m: float = 50.0,
                element: str = "tet4", with_felupe: bool = True) -> dict:
    """The domed block pushed onto a rigid plane rising ``rise_m`` (module docstring): contact force per step."""
    X, tets, bottom, top = domed_block()
    fd = np.sort(np.r_[3 * top, 3 * top + 1, 3 * top + 2])
    body = Body(X, tets, np.zeros(len(tets), int), [law], element)
    ground = Ground(force_N=0.0, normal=[0.0, 0.0, 1.0])
    pb = newton.StaticProblem(body, fixed_dofs=fd, contact=PenaltyContact(bottom, k_N_per_m), ground=ground,
                              ground_q=np.array([X[bottom, 2].min() + rise_m]))
    res = newton.solve(pb, steps=steps, adapt=False)
    ours = np.array([c["contact_force_N"] for c in res.curve])
    out = {"rise_mm": 1e3 * rise_m * np.arange(1, steps + 1) / steps, "force_N": ours,
           "newton_iterations": res.iterations, "contact_nodes": int((res.contact_f > 0).sum()),
           "reaction_balance_rel": float(abs(res.reactions.sum() - (-ours[-1])) / ours[-1])}
    if with_felupe:
        plane = {"nodes": bottom, "normal": np.array([0.0, 0.0, 1.0]), "k_N_per_m": k_N_per_m,
                 "point_m": np.array([EDGE_M / 2, EDGE_M / 2, X[bottom, 2].min()]),
                 "move_m": np.array([0.0, 0.0, rise_m])}
        theirs = felupe_run.solve_static(X, tets, law, fd, np.zeros(len(fd)), steps, plane=plane)
        out["felupe_N"] = theirs["contact_force_N"]
        out["felupe_max_rel_diff"] = _rel(ours, out["felupe_N"])
    return out


def patch_test(law: HyperelasticLaw, element: str = "tet4", F: np.ndarray | None = None, steps: int = 4,
               seed: int = 0) -> dict:
    """Large-strain patch test on a 3 × 3 × 3 box with jittered interior nodes: boundary nodes at F X, interior free.

    Returns the interior nodes' largest distance from F X relative to the largest displacement, and the
    reactions' largest difference from the nodal forces of the homogeneous stress (V P g summed per node)."""
    F = np.array([[1.3, 0.2, 0.0], [0.0, 0.9, 0.1], [0.05, 0.0, 0.75]]) if F is None else np.asarray(F, float)
    m = box_mesh((EDGE_M,) * 3, (3, 3, 3))
    X = m.nodes.copy()
    inner = np.flatnonzero(np.all((X > 1e-9) & (X < EDGE_M - 1e-9), axis=1))
    X[inner] += np.random.default_rng(seed).uniform(-0.15, 0.15, (len(inner), 3)) * EDGE_M / 3
    boundary = np.setdiff1d(np.arange(len(X)), inner)
    fd = (3 * boundary[:, None] + np.arange(3)).ravel()
    target = (X @ F.T - X)
    body = Body(X, m.tets, np.zeros(len(m.tets), int), [law], element)
    pb = newton.StaticProblem(body, fixed_dofs=fd, fixed_values=target.ravel()[fd])
    res = newton.solve(pb, steps=steps, adapt=False)
    u = res.u.reshape(-1, 3)
    err = float(np.abs(u[inner] - target[inner]).max() / np.abs(target).max())
    S, _ = stress_tangent((F.T @ F)[None], np.array([np.linalg.det(F)]), law, tangent=False)
    P = F @ S[0]
    fe = np.einsum("e,iJ,eaJ->eai", body.vol, P, body.G)
    f_exact = np.bincount((3 * m.tets[:, :, None] + np.arange(3)).ravel(), weights=fe.ravel(),
                          minlength=body.n_dof)
    reaction_err = float(np.abs(res.reactions - f_exact[fd]).max() / np.abs(f_exact[fd]).max())
    return {"displacement_error": err, "reaction_error": reaction_err, "newton_iterations": res.iterations,
            "J": float(np.linalg.det(F))}
