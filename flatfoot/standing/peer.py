"""The standing case solved by a peer: FElupe re-runs the model read back from its FEBio file, and the two agree or not.

The peer gets only what the ``.feb`` holds (:func:`flatfoot.standing.febio_read.to_model`): the mesh, each tet's
E and ν, the held nodes, the tendons' nodal forces, the candidates' penalty and the ground's plane, normal and
push. FElupe assembles its own small-strain linear-elastic tets, its own rigid-plane penalty contact
(``ContactRigidPlane``) and solves with its own Newton–Raphson (:func:`flatfoot.interfaces.felupe.solve_linear_plane`);
nothing of :mod:`flatfoot.fe` enters its solve. Its answer is compared with our static equilibrium of the same
case (:func:`flatfoot.fe.integrate.static_equilibrium`): the displacement field, the contact force of every
candidate, the peak nodal pressure and the contact area.
"""

from __future__ import annotations

import numpy as np

from flatfoot.fe import integrate
from flatfoot.interfaces import felupe
from flatfoot.standing.febio_read import Rebuilt


def solve(rb: Rebuilt, log=None, guess_m: float | None = None) -> dict:
    """FElupe's static standing of the rebuilt model (its ground translating, one penalty for every candidate:
    FElupe's rigid plane takes one). ``guess_m``: where FElupe first puts its plane (its advance from touching,
    m), e.g. our solve's; FElupe moves it on unless its own contact force there is the push (default: the advance
    of a rigid foot on every candidate, a lower bound)."""
    m = rb.model
    k = np.unique(m.contact.k_N_per_m)
    if len(k) != 1:
        raise ValueError("the peer solve takes one penalty for every candidate (FElupe's ContactRigidPlane has one "
                         "multiplier): the paper's eq. 4; the area penalty differs from node to node")
    if m.ground.rotates:
        raise ValueError("the peer solve's plane translates only; a rotating ground is not compared")
    g = m.ground
    lowest = float((m.nodes[m.contact.nodes] @ g.normal).min())
    plane_point = g.pivot_m + (lowest - g.pivot_m @ g.normal) * g.normal  # the plane at rest: touching
    held = m.constraints.dofs[::3] // 3
    guess = g.force_N / (k[0] * len(m.contact.nodes)) if guess_m is None else guess_m
    return felupe.solve_linear_plane(m.nodes, rb.tets, rb.E_Pa, rb.nu, held, m.f_ext.reshape(-1, 3),
                                     m.contact.nodes, float(k[0]), g.normal, plane_point, g.force_N, guess, log=log)


def compare(ours: integrate.State, peer: dict, areas_mm2: np.ndarray) -> dict:
    """Ours against the peer's, under chapter 5's summary names: the largest nodal displacement difference over our
    largest displacement, the largest difference of a candidate's contact force over our largest, and the
    relative differences of the peak nodal pressure (force over tributary area ``areas_mm2``) and of the contact
    area (the candidates carrying force)."""
    u_ours = ours.u.reshape(-1, 3)
    f_ours, f_peer = ours.contact_f, np.maximum(peer["contact_force_N"], 0.0)
    p_ours, p_peer = (f / areas_mm2 * 1e3 for f in (f_ours, f_peer))  # N/mm² = MPa → kPa
    area = [float(areas_mm2[f > 1e-9 * f.max()].sum()) for f in (f_ours, f_peer)]
    return {"peer_solver": "FElupe", "peer_displacement_max_rel_diff":
            float(np.abs(peer["u"] - u_ours).max() / np.abs(u_ours).max()),
            "peer_contact_force_rel_diff": float(np.abs(f_peer - f_ours).max() / f_ours.max()),
            "peer_total_contact_force_rel_diff": float(abs(f_peer.sum() - f_ours.sum()) / f_ours.sum()),
            "peer_peak_pressure_rel_diff": float(abs(p_peer.max() - p_ours.max()) / p_ours.max()),
            "peer_contact_area_rel_diff": float(abs(area[1] - area[0]) / area[0]),
            "peer_run_time_s": float(peer["run_time_s"]), "peer_newton_iterations": peer["newton_iterations"],
            "peer_solves": peer["solves"]}
