"""FElupe (PyPI ``felupe``, with ``tensortrax``): the independent nonlinear FE code the hyperelastic solid is checked
against. Everything that touches FElupe is here.

:func:`solve_static` runs one quasi-static problem on a tetrahedral mesh — prescribed displacements ramped over
load increments, optionally a rigid plane pushed into a node set with a per-node penalty
(``felupe.ContactRigidPlane``, frictionless) — with a law of :mod:`flatfoot.fe.hyperelastic` written as a
tensortrax strain energy (FElupe differentiates it itself, so its stress and tangent share no code with ours).
FElupe's own Newton–Raphson solves each increment. SI units.
"""

from __future__ import annotations

import time

import numpy as np


def _energy(C, mu, alpha, bulk, log):
    """W(C) of :mod:`flatfoot.fe.hyperelastic` in tensortrax: the Ogden (or neo-Hooke) isochoric part and U(J)."""
    import tensortrax.math as tm  # noqa: PLC0415

    J = tm.sqrt(tm.linalg.det(C))
    stretch2 = tm.linalg.det(C) ** (-1.0 / 3.0) * tm.linalg.eigvalsh(C)
    W = 2.0 * mu / alpha ** 2 * (tm.sum(stretch2 ** (alpha / 2.0)) - 3.0)
    return W + 0.5 * bulk * (tm.log(J) ** 2 if log else (J - 1.0) ** 2)


def umat(law):
    """The law (a :class:`flatfoot.fe.hyperelastic.HyperelasticLaw`: ``mu_Pa``, ``alpha``, ``bulk_Pa``,
    ``volumetric``) as a FElupe material."""
    import felupe as fem  # noqa: PLC0415

    return fem.Hyperelastic(_energy, mu=law.mu_Pa, alpha=law.alpha, bulk=law.bulk_Pa,
                            log=law.volumetric == "log")


def solve_static(points_m: np.ndarray, tets: np.ndarray, law, fixed_dofs: np.ndarray,
                 fixed_values: np.ndarray, steps: int, plane: dict | None = None, tol: float = 1e-10) -> dict:
    """Increments λ = 1/steps … 1 of the prescribed displacements ``fixed_values`` at ``fixed_dofs`` (3 i + k).

    ``plane``: {"nodes": candidate node ids, "normal": (3,) towards the body, "point_m": (3,) a point of the plane
    at the start, "move_m": (3,) its displacement at full load, "k_N_per_m": penalty per node}.

    Returns {"reactions": (steps, len(fixed_dofs)) internal force at the prescribed DOFs (N), "contact_force_N":
    (steps,), "u": the last displacement (n, 3) (m), "run_time_s"}."""
    import felupe as fem  # noqa: PLC0415

    t0 = time.perf_counter()
    points_m = np.asarray(points_m, float)
    n = len(points_m)
    pts = points_m if plane is None else np.vstack([points_m, plane["point_m"]])
    mesh = fem.Mesh(pts, np.asarray(tets, np.int64), "tetra")
    mesh.points_without_cells = np.zeros(0, dtype=int)  # the plane's centre point carries its own DOFs
    field = fem.FieldContainer([fem.Field(fem.RegionTetra(mesh), dim=3)])
    solid = fem.SolidBody(umat(law), field)
    items = [solid]
    fixed_dofs = np.asarray(fixed_dofs, np.int64)
    fixed_values = np.asarray(fixed_values, float)
    bounds, finals = {}, {}
    for k in range(3):
        on = fixed_dofs % 3 == k
        nodes = fixed_dofs[on] // 3
        order = np.argsort(nodes)
        mask = np.zeros(len(pts), bool)
        mask[nodes] = True
        skip = tuple(j != k for j in range(3))
        bounds[f"u{k}"] = fem.Boundary(field[0], mask=mask, skip=skip, value=0.0)
        finals[f"u{k}"] = fixed_values[on][order]
    if plane is not None:
        contact = fem.ContactRigidPlane(field, points=np.asarray(plane["nodes"]), centerpoint=n,
                                        normal=np.asarray(plane["normal"], float), multiplier=plane["k_N_per_m"])
        items.append(contact)
        mask = np.zeros(len(pts), bool)
        mask[n] = True
        bounds["plane"] = fem.Boundary(field[0], mask=mask, value=0.0)
        finals["plane"] = np.asarray(plane["move_m"], float)
    reactions, contact_N = [], []
    for s in range(1, steps + 1):
        lam = s / steps
        for name, b in bounds.items():
            b.update(lam * finals[name])
        dof0, dof1 = fem.dof.partition(field, bounds)
        ext0 = fem.dof.apply(field, bounds, dof0)
        fem.newtonraphson(field, items=items, dof1=dof1, dof0=dof0, ext0=ext0, tol=tol, verbose=0)
        f = solid.assemble.vector().toarray().ravel()
        reactions.append(f[fixed_dofs])
        if plane is not None:
            contact_N.append(float(contact.assemble.vector().toarray().ravel()[3 * n: 3 * n + 3]
                                   @ np.asarray(plane["normal"], float)))
    return {"reactions": np.array(reactions), "contact_force_N": np.array(contact_N),
            "u": field[0].values[:n].copy(), "run_time_s": time.perf_counter() - t0}


def _hooke(E_Pa: np.ndarray, nu: np.ndarray):
    """Small-strain isotropic Hooke's law with one (E, ν) per cell, as a FElupe material (FElupe's
    ``LinearElastic`` takes one pair for the whole body): σ = λ tr(ε) I + 2μ ε, ℂ = λ I⊗I + 2μ 𝕀ˢʸᵐ."""
    import felupe as fem  # noqa: PLC0415

    lam = E_Pa * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E_Pa / (2 * (1 + nu))
    eye = np.eye(3)
    sym = 0.5 * (np.einsum("ik,jl->ijkl", eye, eye) + np.einsum("il,jk->ijkl", eye, eye))
    C = (np.einsum("ij,kl->ijkl", eye, eye)[..., None, None] * lam + 2 * sym[..., None, None] * mu)

    def stress(x):
        F, statevars = x[0], x[-1]
        H = F - eye[:, :, None, None]
        eps = 0.5 * (H + H.transpose(1, 0, 2, 3))
        tr = np.trace(eps)
        return [lam * tr * eye[:, :, None, None] + 2 * mu * eps, statevars]

    def elasticity(x):
        return [C]

    return fem.Material(stress, elasticity)


def solve_linear_plane(points_m: np.ndarray, tets: np.ndarray, E_Pa: np.ndarray, nu: np.ndarray,
                       fixed_nodes: np.ndarray, forces_N: np.ndarray, candidates: np.ndarray, k_N_per_m: float,
                       normal: np.ndarray, plane_point_m: np.ndarray, push_N: float, guess_m: float,
                       rtol: float = 1e-9, max_solves: int = 30, log=None) -> dict:
    """Linear-elastic static standing in FElupe: small-strain tets with one (E, ν) each (:func:`_hooke`), the
    ``fixed_nodes`` held, nodal ``forces_N`` (n, 3), and a rigid plane (``ContactRigidPlane``, frictionless,
    penalty ``k_N_per_m`` per candidate node) through ``plane_point_m`` with its ``normal`` towards the body, pushed
    into ``candidates`` until its contact force is ``push_N``.

    FElupe's plane moves where it is told, so the push is found by solving for the plane's advance d along the
    normal: FElupe's Newton–Raphson solves the foot at each d, and d moves until the contact force F(d) is within
    ``rtol`` of the push, from ``guess_m`` (and d = 0, the plane touching at rest, if the guess is not already
    there). F is piecewise linear, increasing
    and convex in d (each node that touches adds stiffness), so a secant through two points above the push lands
    above it again and converges from above, exactly once both lie on the last linear piece; points above are
    first found by extrapolating from below and by halving the bracket.

    Returns {"u": (n, 3) m, "contact_force_N": (len(candidates),) normal force per candidate, "advance_m": d,
    "solves", "newton_iterations", "run_time_s"}."""
    import felupe as fem  # noqa: PLC0415
    import pypardiso  # noqa: PLC0415

    t0 = time.perf_counter()
    points_m = np.asarray(points_m, float)
    n = len(points_m)
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    mesh = fem.Mesh(np.vstack([points_m, plane_point_m]), np.asarray(tets, np.int64), "tetra")
    mesh.points_without_cells = np.zeros(0, dtype=int)  # the plane's centre point carries its own DOFs
    field = fem.FieldContainer([fem.Field(fem.RegionTetra(mesh), dim=3)])
    solid = fem.SolidBody(_hooke(np.asarray(E_Pa, float), np.asarray(nu, float)), field)
    loaded = np.flatnonzero(np.abs(forces_N).sum(axis=1) > 0)
    load = fem.PointLoad(field, loaded, np.asarray(forces_N, float)[loaded])
    candidates = np.asarray(candidates, np.int64)
    plane = fem.ContactRigidPlane(field, points=candidates, centerpoint=n, normal=normal, multiplier=float(k_N_per_m))
    held = np.zeros(n + 1, bool)
    held[np.asarray(fixed_nodes, np.int64)] = True
    centre = np.zeros(n + 1, bool)
    centre[n] = True
    bounds = {"fixed": fem.Boundary(field[0], mask=held), "plane": fem.Boundary(field[0], mask=centre)}
    its = []

    def force(d: float) -> float:
        bounds["plane"].update(d * normal)
        dof0, dof1 = fem.dof.partition(field, bounds)
        res = fem.newtonraphson(field, items=[solid, load, plane], dof1=dof1, dof0=dof0,
                                ext0=fem.dof.apply(field, bounds, dof0), tol=1e-10, verbose=0,
                                solver=pypardiso.spsolve)
        its.append(int(res.iterations))
        f = plane.assemble.vector().toarray().ravel()
        if log:
            log(f"FElupe: plane advanced {d * 1e3:.4f} mm, contact force {f[3 * n:3 * n + 3] @ normal:.2f} N "
                f"({res.iterations} Newton iterations)")
        return float(f[3 * n:3 * n + 3] @ normal)  # the foot's push on the plane's centre point

    tried = [(guess_m, force(guess_m))]
    if abs(tried[0][1] - push_N) > rtol * push_N:  # the tendons alone may already press the sole on the plane
        tried.insert(0, (0.0, force(0.0)))
    for _ in range(max_solves):
        if abs(tried[-1][1] - push_N) <= rtol * push_N:
            break
        below = max(d for d, f in tried if f <= push_N) if any(f <= push_N for _, f in tried) else 0.0
        above = sorted((d, f) for d, f in tried if f > push_N)
        if len(above) >= 2:  # the secant through the two nearest points above: on a convex F it stays above
            (a, fa), (b, fb) = above[:2]
            d = a - (fa - push_N) * (b - a) / (fb - fa)
        elif above:  # one point above: halve the bracket for a second
            d = 0.5 * (below + above[0][0])
        else:  # all below: the secant of the two farthest overshoots the root (F is convex)
            (a, fa), (b, fb) = sorted(tried)[-2:]
            d = b + (push_N - fb) * (b - a) / (fb - fa) if fb > fa else 2 * b
        if above and not below < d < above[0][0]:
            d = 0.5 * (below + above[0][0])
        tried.append((d, force(d)))
    else:
        raise RuntimeError(f"FElupe's plane did not reach the push of {push_N:.1f} N in {max_solves} solves "
                           f"(last {tried[-1][1]:.3f} N at {tried[-1][0] * 1e3:.4f} mm)")
    its_total = int(sum(its))
    fvec = plane.assemble.vector().toarray().ravel()[:3 * n].reshape(-1, 3)
    return {"u": field[0].values[:n].copy(), "contact_force_N": -fvec[candidates] @ normal,
            "advance_m": tried[-1][0], "solves": len(its), "newton_iterations": its_total,
            "run_time_s": time.perf_counter() - t0}
