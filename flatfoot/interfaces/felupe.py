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
