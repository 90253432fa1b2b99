"""Hertz's elastic sphere on a rigid plane: the verification of the ground contact (issue 32 item 2, chapter 4).

An elastic hemisphere of radius R, held at its flat equatorial face, is pressed onto the rigid ground by a force F
through the package's own contact (the ground block, penalty contact, the static equilibrium of eq. 3). Hertz's
solution for a sphere on a rigid half-space (Johnson, *Contact Mechanics*, 1985, §4.2) gives the contact radius
and the peak pressure

    a = (3 F R / (4 E*))^(1/3),    p0 = 3 F / (2 π a²),    E* = E / (1 − ν²),

valid for a ≪ R (small strain). The sole's contact is the foot's; here the penalty is the area-consistent form
(pressure stiffness k_p times each node's tributary area), stiff enough that the penetration is a small fraction
of the approach a²/R. The hemisphere's surface is graded (rings of geometrically growing spacing from the pole) so
that the contact patch is resolved without meshing the whole body finely; TetGen grades the interior from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.spatial import ConvexHull

from flatfoot.fe import assembly, constraints, contact, integrate
from flatfoot.fe.materials import Material
from flatfoot.geometry.tets import tet_volumes
from flatfoot.interfaces import tetgen
from flatfoot.mesh import node_sets
from flatfoot.mesh.heal import face_neighbours


@dataclass(frozen=True)
class HertzCase:
    """The verification case, SI units."""

    radius_m: float = 0.02
    E_Pa: float = 1.0e6
    nu: float = 0.3
    force_N: float = 0.586  #: gives a ≈ 2 mm (a / R ≈ 0.1) for the defaults
    k_pressure_Pa_per_m: float = 1.0e12  #: penetration ≈ p0 / k_p ≈ 7e-8 m, 0.04 % of the approach a²/R

    @property
    def E_star_Pa(self) -> float:
        return self.E_Pa / (1 - self.nu ** 2)

    @property
    def a_m(self) -> float:
        """Hertz's contact radius."""
        return (3 * self.force_N * self.radius_m / (4 * self.E_star_Pa)) ** (1 / 3)

    @property
    def p0_Pa(self) -> float:
        """Hertz's peak pressure."""
        return 3 * self.force_N / (2 * np.pi * self.a_m ** 2)


def graded_hemisphere(radius_m: float, h_pole_m: float, growth: float = 1.15, h_max_m: float | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """A closed hemisphere surface, pole at the origin, flat face at z = R: points on rings about the pole whose
    arc spacing grows from ``h_pole_m`` by ``growth`` per ring up to ``h_max_m`` (default R/5), triangulated as
    their convex hull (outward). Returns vertices ``(n, 3)`` (m) and faces ``(k, 3)``."""
    h_max = h_max_m or radius_m / 5
    pts, theta, h = [np.zeros(3)], 0.0, h_pole_m
    while theta < np.pi / 2:
        theta = min(theta + h / radius_m, np.pi / 2)
        r = radius_m * np.sin(theta)
        n = max(6, int(round(2 * np.pi * r / h)))
        phi = 2 * np.pi * (np.arange(n) + 0.5 * (len(pts) % 2)) / n
        pts += list(np.c_[r * np.cos(phi), r * np.sin(phi), np.full(n, radius_m * (1 - np.cos(theta)))])
        h = min(h * growth, h_max)
    V = np.array(pts)
    hull = ConvexHull(V)
    F = hull.simplices.copy()
    centre = V.mean(axis=0)
    out = np.einsum("ij,ij->i", np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), V[F[:, 0]] - centre) < 0
    F[out] = F[out][:, ::-1]
    return V, F


def _ball(centre: np.ndarray, radius: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed sphere surface of about edge ``h`` (an icosphere, outward)."""
    k = int(np.clip(np.ceil(np.log2(1.1 * radius / h)), 1, 6))
    m = trimesh.creation.icosphere(subdivisions=k, radius=radius)
    return np.asarray(m.vertices) + centre, np.asarray(m.faces)


def mesh(case: HertzCase, h_pole_m: float, growth: float = 1.06, zones: tuple[tuple[float, float], ...] = (),
         quality: float = 1.5, gap: float = 0.15) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The graded hemisphere filled by TetGen, with ``zones``: nested balls (radius, largest edge, both in units
    of Hertz's a) on the axis above the pole, the k-th (outermost first) ``gap``·(k + 1)·a above it, inside which
    tets are at most of that edge, so that the stress under the contact is resolved. Returns nodes ``(n, 3)`` (m),
    tets ``(m, 4)`` and the outer faces ``(k, 3)``."""
    a = case.a_m
    V, F = graded_hemisphere(case.radius_m, h_pole_m, growth)
    points, faces, seeds, vmax = [V], [F], [np.array([0.0, 0.0, 0.97 * case.radius_m])], [-1.0]
    offset = len(V)
    balls = sorted(zones, reverse=True)  # outermost first; each inner ball's bottom lies deeper under the pole
    for k, (rho, h) in enumerate(balls):
        centre = np.array([0.0, 0.0, rho * a + gap * a * (k + 1)])
        bv, bf = _ball(centre, rho * a, 0.8 * h * a)
        points.append(bv)
        faces.append(bf + offset)
        offset += len(bv)
        # the region between this ball and the next: seeded just under this ball's top (the innermost: its centre)
        seeds.append(centre + [0.0, 0.0, 0.95 * rho * a] if k + 1 < len(balls) else centre)
        vmax.append((h * a) ** 3 / (6 * np.sqrt(2)))  # a regular tet of edge h·a
    arrays = {"points": np.vstack(points), "faces": np.vstack(faces), "seeds": np.array(seeds),
              "max_volume": np.array(vmax), "switches": np.array(f"pq{quality}AaQ")}
    result, log = tetgen.run_moved(arrays, np.zeros(3), 600.0, 8.0)
    if result is None:
        raise RuntimeError(f"TetGen failed on the Hertz hemisphere: {log[-300:]}")
    nodes, tets = np.asarray(result["nodes"], float), np.asarray(result["tets"], dtype=np.int64)
    # TetGen's Steiner points on the curved surface lie on chords, up to h²/8R inside the sphere: more than the
    # penetration of a stiff penalty, so they would lose contact. Every outer node below the flat face goes back
    # onto the sphere (a move of at most that sagitta).
    *_, bnd = face_neighbours(tets)
    outer = np.unique(bnd[:, 1:])
    centre = np.array([0.0, 0.0, case.radius_m])
    curved = outer[nodes[outer, 2] < case.radius_m * (1 - 1e-9)]
    d = nodes[curved] - centre
    nodes[curved] = centre + d * (case.radius_m / np.linalg.norm(d, axis=1))[:, None]
    flip = tet_volumes(nodes, tets) < 0
    tets[flip] = tets[flip][:, [0, 2, 1, 3]]
    faces = bnd[:, 1:].copy()
    faces[flip[bnd[:, 0]]] = faces[flip[bnd[:, 0]]][:, ::-1]  # a flipped tet's outer face turns with it
    return nodes, tets, faces


def solve(case: HertzCase = HertzCase(), h_pole_m: float = 2.5e-4, growth: float = 1.06,
          zones: tuple[tuple[float, float], ...] = ((1.5, 0.2), (4.0, 0.5)), quality: float = 1.5) -> dict:
    """The hemisphere pressed on the ground, solved statically; its contact radius and peak pressure beside
    Hertz's. The FE contact radius is the one of the contact forces' second moment: for Hertz's pressure
    ⟨r²⟩ = ∫ r² p dA / F = (2/5) a², so a = √(5⟨r²⟩/2), which the edge nodes, where the pressure falls to zero
    between two nodes, hardly move. The peak p0 is the amplitude of the semi-ellipse p0 √(1 − r²/a²) fitted to the
    nodal pressures (area-weighted least squares), with the rms of the nodal pressures about it; the largest
    nodal pressure is reported beside it, since single nodes scatter on an unstructured sole (as on the foot's)."""
    nodes, tets, outer = mesh(case, h_pole_m, growth, zones, quality)
    mat = {"solid": Material("solid", 1000.0, case.E_Pa, 0.0, case.nu)}
    P = assembly.assemble_partial(nodes, tets, np.zeros(len(tets), dtype=int), ["solid"])
    K = P.K_ela(mat)
    top = np.flatnonzero(np.isclose(nodes[:, 2], case.radius_m, atol=1e-9 * case.radius_m))
    # the contact candidates as on the sole: outer faces facing the ground, within half the radius of the pole
    _, area = node_sets.ground_facing(nodes, outer, np.array([0.0, 0.0, 1.0]), 0.0, 0.5 * case.radius_m)
    cand = np.flatnonzero(area > 0)
    pc = contact.area_penalty(cand, area[cand], case.k_pressure_Pa_per_m)
    zero = sp.csr_matrix(K.shape)
    # a static solve: no damping, and any positive inertia (the Model needs one; the static equilibrium ignores it)
    model = integrate.Model(nodes, K, zero, sp.identity(K.shape[0], format="csr"),
                            constraints.fixed_nodes(top), None, pc, contact.Ground(force_N=case.force_N))
    st = integrate.static_equilibrium(model)
    f = st.contact_f
    p = f / area[cand]
    r = np.linalg.norm(nodes[cand, :2], axis=1)
    on = f > 0
    a_fe, p0_fit, rms = fitted_patch(r, f, area[cand])
    return {"a_m": a_fe, "a_hertz_m": case.a_m, "p0_Pa": p0_fit, "p0_hertz_Pa": case.p0_Pa,
            "nodal_peak_Pa": float(p.max()),
            "radius_rel_error": float(abs(a_fe - case.a_m) / case.a_m),
            "peak_rel_error": float(abs(p0_fit - case.p0_Pa) / case.p0_Pa),
            "nodal_peak_rel_error": float(abs(p.max() - case.p0_Pa) / case.p0_Pa),
            "shape_rms_rel": float(rms),  # the nodal pressures about the fitted semi-ellipse, rms over the patch
            "force_balance_rel_error": float(abs(f.sum() - case.force_N) / case.force_N),
            "h_pole_m": h_pole_m, "n_nodes": int(len(nodes)), "n_tets": int(len(tets)),
            "n_contact_nodes": int(on.sum()), "r_m": r, "p_Pa": p}


def fitted_patch(r: np.ndarray, f: np.ndarray, area: np.ndarray) -> tuple[float, float, float]:
    """The contact patch of nodal forces ``f`` (N) at radii ``r`` (m) with tributary areas ``area`` (m²), read as
    Hertz's (:func:`solve`): the radius a = √(5⟨r²⟩/2) of the forces' second moment, the amplitude p0 of the
    semi-ellipse p0 √(1 − r²/a²) fitted to the nodal pressures f / area (area-weighted least squares), and the
    rms of the pressures inside a about it over p0."""
    p = f / area
    a = float(np.sqrt(2.5 * (f @ r ** 2) / f.sum()))
    shape = np.sqrt(np.clip(1 - (r / a) ** 2, 0.0, None))
    p0 = float((area * p) @ shape / (area @ shape ** 2))
    inside = r < a
    rms = float(np.sqrt(np.average((p[inside] - p0 * shape[inside]) ** 2, weights=area[inside])) / p0)
    return a, p0, rms


#: Mesh levels of the verification: surface spacing at the pole (m) and the refinement zones (radius, edge; in a).
LEVELS = ((5e-4, ((1.5, 0.4), (4.0, 1.0))), (3.5e-4, ((1.5, 0.28), (4.0, 0.7))), (2.5e-4, ((1.5, 0.2), (4.0, 0.5))))


def study(case: HertzCase = HertzCase(), levels=LEVELS, growth: float = 1.06) -> list[dict]:
    """:func:`solve` on each of ``levels`` (coarse to fine)."""
    return [solve(case, h, growth, zones) for h, zones in levels]
