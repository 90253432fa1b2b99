"""Verification of the deformable contact (:mod:`flatfoot.fe.articulation`) against analytical solutions.

- :func:`two_blocks`: two elastic blocks stacked on non-matching meshes, the lower one on rollers, the upper one
  pressed by a uniform pressure p on its top, every side free to expand. The exact solution is uniaxial stress
  σ_zz = −p throughout, so the contact pressure is p everywhere on the interface (the contact patch test).
- :func:`hertz_on_block`: an elastic hemisphere pressed on an elastic block of the same material (Hertz, Johnson,
  *Contact Mechanics*, 1985, §4.2, with E* = E / (2 (1 − ν²)) for the pair). Two faceted spheres pole to pole were
  tried first: at a stiff penalty the penetration (0.07 µm) is far below the facets' sagitta (h²/8R ≈ 1.6 µm for
  0.5 mm facets), the contact then runs over facet edges and vertices, and Newton stalls; a flat master face
  has no such roughness.
- :func:`hinge`: two bones joined by one ligament and meeting at a contact pivot, turned by a couple: the rotation
  the lever arm predicts.
SI units.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from flatfoot.fe import assembly, hertz, newton
from flatfoot.fe.articulation import ContactBody, Interface, LinearBody
from flatfoot.fe.materials import lame
from flatfoot.fe.reference_meshes import box_mesh, faces_on
from flatfoot.fe.verification import face_areas
from flatfoot.geometry.rigid import small_rigid_motion


def _outward(nodes: np.ndarray, faces: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """``faces`` ordered so that their normals point along ``direction`` (a plane's outward side)."""
    n = np.cross(nodes[faces[:, 1]] - nodes[faces[:, 0]], nodes[faces[:, 2]] - nodes[faces[:, 0]])
    out = faces.copy()
    flip = n @ direction < 0
    out[flip] = out[flip][:, ::-1]
    return out


def two_blocks(L: float = 0.01, H: float = 0.005, cells_lower: int = 5, cells_upper: int = 7,
               E_Pa: float = 1.0e6, nu: float = 0.4, p_Pa: float = 1.0e4, k_p_Pa_per_m: float = 1.0e11,
               level: int = 1) -> dict:
    """The contact patch test (module docstring). The upper block's bottom face is the slave face (4**``level``
    points per triangle). Returns the slave nodes' pressures (force over tributary area) against p: their largest
    and mean relative error, the force balance, the Newton iterations."""
    lo = box_mesh((L, L, H), (cells_lower, cells_lower, 3))
    up = box_mesh((L, L, H), (cells_upper, cells_upper, 4))
    nodes = np.vstack([lo.nodes - [0, 0, H], up.nodes])
    n_lo = len(lo.nodes)
    tets = np.vstack([lo.tets, up.tets + n_lo])
    lam, mu = lame(E_Pa, nu)
    K = assembly.stiffness(nodes, tets, np.full(len(tets), lam), np.full(len(tets), mu))
    top_lo = np.isclose(nodes[:, 2], 0.0) & (np.arange(len(nodes)) < n_lo)
    bottom_up = np.isclose(nodes[:, 2], 0.0) & (np.arange(len(nodes)) >= n_lo)
    master = _outward(nodes, faces_on(lo, top_lo[:n_lo]), np.array([0, 0, 1.0]))
    slave_faces = faces_on(up, bottom_up[n_lo:]) + n_lo
    itf = Interface("blocks", slave_faces, master, k_p_Pa_per_m, level=level)
    slave = itf.slave
    area = face_areas(nodes, slave_faces)[slave]
    top = np.flatnonzero(np.isclose(nodes[:, 2], H) & ~top_lo)
    f_ext = np.zeros((len(nodes), 3))
    top_faces = faces_on(up, np.isclose(up.nodes[:, 2], H)) + n_lo
    f_ext[:, 2] = -p_Pa * face_areas(nodes, top_faces)
    # rollers: the lower block's bottom in z, both blocks' x = 0 and y = 0 sides in x and y (symmetry planes)
    fixed = np.r_[3 * np.flatnonzero(np.isclose(nodes[:, 2], -H)) + 2, 3 * np.flatnonzero(np.isclose(nodes[:, 0], 0)),
                  3 * np.flatnonzero(np.isclose(nodes[:, 1], 0)) + 1]
    body = ContactBody(LinearBody(nodes, K), [itf])
    res = newton.solve(newton.StaticProblem(body, f_ext.ravel(), np.unique(fixed)), steps=1, tol=1e-10)
    f = body.forces(res.u)["blocks"]
    p = f / area
    err = np.abs(p / p_Pa - 1)
    return {"p_rel_error_max": float(err.max()), "p_rel_error_mean": float(err.mean()),
            "force_balance_rel_error": float(abs(f.sum() - p_Pa * L * L) / (p_Pa * L * L)),
            "newton_iterations": res.iterations, "n_slave": int(len(slave)), "n_master_facets": int(len(master)),
            "top_uz_m": float(res.u.reshape(-1, 3)[top, 2].mean())}


def graded_block(half_width_m: float, depth_m: float, cells: tuple[int, int], power: float = 2.0):
    """A structured tet mesh of [−W, W]² × [−D, 0], its nodes crowded towards the top's centre: the grid's
    coordinates s ∈ [−1, 1] (in depth t ∈ [0, 1]) mapped to W sign(s)|s|^power (−D t^power). Returns the
    :class:`~flatfoot.fe.reference_meshes.RefMesh` (a monotone map per axis keeps every tet positive)."""
    n_xy, n_z = cells
    m = box_mesh((2.0, 2.0, 1.0), (n_xy, n_xy, n_z))
    s = m.nodes[:, :2] - 1.0
    m.nodes = np.c_[half_width_m * np.sign(s) * np.abs(s) ** power, -depth_m * (1.0 - m.nodes[:, 2]) ** power]
    return m


def hertz_on_block(case: hertz.HertzCase = hertz.HertzCase(), h_pole_m: float = 5e-4,
                   zones: tuple[tuple[float, float], ...] = ((1.5, 0.4), (4.0, 1.0)), block_cells: tuple[int, int] =
                   (24, 12), level: int = 1) -> dict:
    """The hemisphere of ``case`` (radius R, E, ν; pole at the origin, flat face held and moved down) pressed on a
    block of the same material, 20 R wide and 10 R deep on a fixed base, its top at z = 0 (a deformable half-space
    for a ≪ R): Hertz (Johnson 1985, §4.2) with E* = E / (2 (1 − ν²)) for the pair and the sphere's R:
    a = (3 F R / (4 E*))^(1/3), p0 = 3 F / (2 π a²), approach δ = a² / R. The hemisphere's face near the pole is
    the slave face (area penalty ``case.k_pressure_Pa_per_m``), the block's top the master. Its flat face is moved
    down by the approach δ of ``case.force_N``; the contact radius from the slave forces' second moment,
    a = √(5⟨r²⟩/2), and the peak of the semi-ellipse fitted to the nodal pressures (as
    :func:`flatfoot.fe.hertz.solve`) against Hertz's for the force the solve transmits."""
    V, T, F = hertz.mesh(case, h_pole_m, 1.06, zones)  # pole at the origin, flat face at z = R
    R = case.radius_m
    blk = graded_block(R, R / 2, block_cells)
    n1 = len(V)
    nodes, tets = np.vstack([V, blk.nodes]), np.vstack([T, blk.tets + n1])
    lam, mu = lame(case.E_Pa, case.nu)
    K = assembly.stiffness(nodes, tets, np.full(len(tets), lam), np.full(len(tets), mu))
    near = (V[F][:, :, 2] < 0.3 * R).all(axis=1)
    top = np.isclose(blk.nodes[:, 2], 0.0)
    master = _outward(blk.nodes, faces_on(blk, top), np.array([0.0, 0.0, 1.0])) + n1
    itf = Interface("sphere_on_block", F[near], master, case.k_pressure_Pa_per_m, level=level)
    slave = itf.slave
    area = face_areas(V, F[near])
    E_star = case.E_Pa / (2 * (1 - case.nu ** 2))
    a = (3 * case.force_N * R / (4 * E_star)) ** (1 / 3)
    delta = a ** 2 / R
    held = np.flatnonzero(np.isclose(V[:, 2], R, atol=1e-9 * R))
    base = n1 + np.flatnonzero(np.isclose(blk.nodes[:, 2], -R / 2))
    dofs = np.r_[(3 * held[:, None] + np.arange(3)).ravel(), (3 * base[:, None] + np.arange(3)).ravel()]
    values = np.zeros(len(dofs))
    values[2:3 * len(held):3] = -delta
    body = ContactBody(LinearBody(nodes, K), [itf])
    # one increment: a linear body in frictionless penalty contact has a convex energy, so its minimum does not
    # depend on the path (four increments gave the same radius and peak to 1e-9 in 69 iterations against 18)
    res = newton.solve(newton.StaticProblem(body, None, dofs, values), steps=1, tol=1e-8)
    f = body.forces(res.u)["sphere_on_block"]
    force = float(f.sum())
    a_h = (3 * force * R / (4 * E_star)) ** (1 / 3)
    p0_h = 3 * force / (2 * np.pi * a_h ** 2)
    p = f / area[slave]
    r = np.linalg.norm(V[slave, :2], axis=1)
    a_fe, p0_fe, _ = hertz.fitted_patch(r, f, area[slave])
    return {"a_m": a_fe, "a_hertz_m": a_h, "p0_Pa": p0_fe, "p0_hertz_Pa": p0_h, "force_N": force,
            "force_hertz_N": case.force_N, "radius_rel_error": abs(a_fe - a_h) / a_h,
            "peak_rel_error": abs(p0_fe - p0_h) / p0_h, "approach_force_rel_error": abs(force - case.force_N) /
            case.force_N, "newton_iterations": res.iterations, "n_nodes": int(len(nodes)),
            "n_tets": int(len(tets)), "n_contact_nodes": int((f > 0).sum()), "r_m": r, "p_Pa": p}


def _merge(nodes: np.ndarray, tets: np.ndarray, pairs: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """``tets`` with the nodes of each pair (ids a, ids b) that coincide merged into a's (bonded faces)."""
    keep = np.arange(len(nodes))
    for a, b in pairs:
        d, j = cKDTree(nodes[a]).query(nodes[b])
        on = d < 1e-12
        keep[b[on]] = a[j[on]]
    return keep[tets]


def hinge(E_ligament_Pa: float = 2.6e8, moment_Nm: float = 0.05, gap_m: float = 2e-3, k_p_Pa_per_m: float = 1e13,
          level: int = 1) -> dict:
    """Two bones and one ligament: a hinge. Bone A ([−10, 0] × [0, 10] × [0, 10] mm) is held; bone B lies
    ``gap_m`` beyond it; a pad of bone on A's face, 1 mm tall at the bottom, meets B's face in contact (the
    pivot), and a ligament block (2 mm long, 10 × 1 mm², ν = 0, bonded to both bones) joins their tops at
    z = 9–10 mm. A couple of ``moment_Nm`` turns B about y, closing the pivot and stretching the ligament.
    Bones and pad are nearly rigid (E = 1e12 Pa; at bone's 7.3 GPa the bones' own deformation turns B 19 % further),
    so B turns rigidly by θ about the contact force's centre z_c and the ligament strains by θ (z − z_c) / L: the
    moment it carries is E w θ ((z₁ − z_c)³ − (z₀ − z_c)³) / (3 L), which gives the lever arm's prediction
    θ = 3 M L / (E w ((z₁ − z_c)³ − (z₀ − z_c)³)). Returns θ from the FE (fitted to B's nodes) against it."""
    mm = 1e-3
    g = gap_m
    A = box_mesh((10 * mm, 10 * mm, 10 * mm), (10, 10, 10))
    B = box_mesh((10 * mm, 10 * mm, 10 * mm), (10, 10, 10))
    pad = box_mesh((g, 10 * mm, 1 * mm), (2, 10, 1))  # on the bones' 1 mm grid: its face conforms to A's
    lig = box_mesh((g, 10 * mm, 1 * mm), (2, 10, 1))
    parts = [(A.nodes - [10 * mm, 0, 0], A.tets), (B.nodes + [g, 0, 0], B.tets), (pad.nodes, pad.tets),
             (lig.nodes + [0, 0, 9 * mm], lig.tets)]
    offsets = np.cumsum([0] + [len(n) for n, _ in parts])
    nodes = np.vstack([n for n, _ in parts])
    ids = [np.arange(offsets[k], offsets[k + 1]) for k in range(4)]
    tets = np.vstack([t + offsets[k] for k, (_, t) in enumerate(parts)])
    part = np.repeat(np.arange(4), [len(t) for _, t in parts])
    tets = _merge(nodes, tets, [(ids[0], ids[2]), (ids[0], ids[3]), (ids[1], ids[3])])  # pad on A, ligament on both
    used = np.unique(tets)
    E = np.where(part == 3, E_ligament_Pa, 1e12)  # bones and pad nearly rigid: the hinge, not the bones, turns
    nu = np.where(part == 3, 0.0, 0.3)
    K = assembly.stiffness(nodes, tets, E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu)))
    pad_face = faces_on(pad, np.isclose(pad.nodes[:, 0], g)) + offsets[2]
    b_face = faces_on(B, np.isclose(B.nodes[:, 0], 0.0) & (B.nodes[:, 2] < 1.5 * mm)) + offsets[1]
    master = _outward(nodes, b_face, np.array([-1.0, 0, 0]))
    itf = Interface("pivot", pad_face, master, k_p_Pa_per_m, level=level)
    held = np.intersect1d(ids[0], used)
    # the couple: −F (z) on B's far face, +F on its plane 5 mm nearer: M = F · 5 mm about y
    xB = nodes[ids[1], 0]
    far, near = ids[1][np.isclose(xB, g + 10 * mm)], ids[1][np.isclose(xB, g + 5 * mm)]
    F = moment_Nm / (5 * mm)
    f = np.zeros((len(nodes), 3))
    f[far, 2] -= F / len(far)
    f[near, 2] += F / len(near)
    fixed = np.r_[(3 * held[:, None] + np.arange(3)).ravel(),
                  (3 * np.setdiff1d(np.arange(len(nodes)), used)[:, None] + np.arange(3)).ravel()]
    body = ContactBody(LinearBody(nodes, K), [itf])
    res = newton.solve(newton.StaticProblem(body, f.ravel(), fixed), steps=1, tol=1e-9)
    U = res.u.reshape(-1, 3)
    bnodes = np.intersect1d(ids[1], used)
    _, theta = small_rigid_motion(nodes[bnodes], U[bnodes])
    fc = body.forces(res.u)["pivot"]
    z_c = float(fc @ nodes[itf.slave, 2] / fc.sum())
    z0, z1 = 9 * mm, 10 * mm
    predicted = 3 * moment_Nm * g / (E_ligament_Pa * 10 * mm * ((z1 - z_c) ** 3 - (z0 - z_c) ** 3))
    return {"theta_rad": float(abs(theta[1])), "theta_predicted_rad": float(predicted),
            "rotation_rel_error": float(abs(abs(theta[1]) - predicted) / predicted), "pivot_height_mm": z_c / mm,
            "pivot_force_N": float(fc.sum()), "off_axis_rotation_rad": float(np.hypot(theta[0], theta[2])),
            "newton_iterations": res.iterations}
