"""Total-Lagrangian large-deformation solid of linear tetrahedra: internal force, consistent tangent and energy.

Per element, with reference shape-function gradients g_a (a = 1…4, :func:`flatfoot.fe.assembly.tet_geometry`) and
volume V, the deformation gradient is F = I + Σ_a u_a ⊗ g_a, and with S and ℂ of the element's law
(:mod:`flatfoot.fe.hyperelastic`), P = F S,

    f_a,i    = V P_iJ g_aJ
    K_ab,ik  = V g_aJ A_iJkL g_bL,      A_iJkL = δ_ik S_JL + F_iM F_kN ℂ_MJNL

(the first elasticity tensor A = ∂P/∂F). Two volumetric treatments:

* ``tet4``: each element's own U(J_e).
* ``nodal_pressure_tet4``: the average-nodal-pressure tetrahedron in large deformation (Bonet & Burton 1998,
  *Commun Numer Meth Eng* 14:437): the volumetric energy is Σ_a V_a U(J̄_a) over the law's nodes, with the nodal
  volume ratio J̄_a = v_a / V_a and v_a = Σ_e v_e / 4 (v_e the element's current volume). Its gradient is the element
  force of the pressure p̄_e = ¼ Σ_{a∈e} U'(J̄_a) (S_vol = J p̄_e C⁻¹), its Hessian that element term plus the
  coupling Dᵀ diag(U''(J̄_a) / V_a) D, D_a,bi = Σ_{e ∋ a, b} (v_e / 4) (F⁻ᵀ g_b)_i = ∂v_a/∂x_bi. A homogeneous
  deformation is reproduced exactly (J̄_a = J), so the element passes the large-strain patch test, and one
  volumetric constraint per node instead of per element keeps it from locking (the linear counterpart is
  :mod:`flatfoot.fe.nodal_pressure`).

Elements of other materials may stay linear (small strain): ``K_lin`` adds K_lin u to the force. Vectorised over
elements; SI units (nodes in m, forces in N, energy in J).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from flatfoot.fe.assembly import MeshError, build_pattern, tet_geometry
from flatfoot.fe.hyperelastic import HyperelasticLaw, energy_density, stress_tangent

ELEMENTS = ("tet4", "nodal_pressure_tet4")


class InvertedElement(MeshError):
    """An element turned inside out (J ≤ 0) under the displacement tried."""


@dataclass
class Body:
    """The hyperelastic elements of a mesh (and the linear rest, as ``K_lin``)."""
    nodes: np.ndarray  #: (n, 3) reference positions (m)
    tets: np.ndarray  #: (ne, 4) the hyperelastic elements
    law_of_tet: np.ndarray  #: (ne,) index into ``laws``
    laws: list[HyperelasticLaw]
    element: str = "tet4"  #: "tet4" or "nodal_pressure_tet4"
    K_lin: sp.csr_matrix | None = None  #: small-strain stiffness of the other elements (3n × 3n, N/m)
    G: np.ndarray = field(init=False, repr=False)
    vol: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self.nodes = np.asarray(self.nodes, float)
        self.tets = np.asarray(self.tets, np.int64)
        self.law_of_tet = np.asarray(self.law_of_tet, np.int64)
        if self.element not in ELEMENTS:
            raise ValueError(f"element must be one of {ELEMENTS}, got {self.element!r}")
        if self.law_of_tet.shape != (len(self.tets),) or (len(self.tets) and (
                self.law_of_tet.min() < 0 or self.law_of_tet.max() >= len(self.laws))):
            raise MeshError(f"law_of_tet must give one index into the {len(self.laws)} laws per tetrahedron")
        self.G, self.vol = tet_geometry(self.nodes, self.tets)
        self.pattern = build_pattern(self.tets, len(self.nodes))
        self._groups = [np.flatnonzero(self.law_of_tet == k) for k in range(len(self.laws))]
        n = len(self.nodes)
        self._V_a = [np.bincount(self.tets[e].ravel(), weights=np.repeat(self.vol[e] / 4.0, 4), minlength=n)
                     for e in self._groups]

    @property
    def n_dof(self) -> int:
        return 3 * len(self.nodes)

    def deformation_gradient(self, u: np.ndarray) -> np.ndarray:
        """F per element (ne, 3, 3)."""
        U = u.reshape(-1, 3)[self.tets]
        return np.eye(3) + np.einsum("eai,eaj->eij", U, self.G)

    def _nodal_J(self, k: int, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J̄_a of law ``k``'s nodes (n,) (1 off them) and its elements' p̄_e."""
        e = self._groups[k]
        v_a = np.bincount(self.tets[e].ravel(), weights=np.repeat(self.vol[e] * J[e] / 4.0, 4),
                          minlength=len(self.nodes))
        V_a = self._V_a[k]
        Jbar = np.divide(v_a, V_a, out=np.ones_like(v_a), where=V_a > 0)
        return Jbar, V_a

    def energy(self, u: np.ndarray) -> float:
        """Stored energy (J) of the displacement ``u`` (3n,); inf if an element inverts."""
        F = self.deformation_gradient(u)
        J = np.linalg.det(F)
        if (J <= 0).any():
            return np.inf
        C = np.einsum("eki,ekj->eij", F, F)
        total = 0.0
        for k, law in enumerate(self.laws):
            e = self._groups[k]
            nodal = self.element == "nodal_pressure_tet4"
            total += float(self.vol[e] @ energy_density(C[e], J[e], law, volumetric=not nodal))
            if nodal:
                Jbar, V_a = self._nodal_J(k, J)
                on = V_a > 0
                total += float(V_a[on] @ law.U(Jbar[on]))
        if self.K_lin is not None:
            total += 0.5 * float(u @ (self.K_lin @ u))
        return total

    def evaluate(self, u: np.ndarray, tangent: bool = True) -> tuple[np.ndarray, sp.csr_matrix | None]:
        """Internal force f_int (3n,) (N) and, if ``tangent``, the consistent tangent K_T (3n × 3n, N/m) at ``u``.

        Raises :class:`InvertedElement` if an element has J ≤ 0."""
        F = self.deformation_gradient(u)
        J = np.linalg.det(F)
        if (J <= 0).any():
            bad = int(np.argmin(J))
            raise InvertedElement(f"{int((J <= 0).sum())} elements inverted (element {bad}: J = {J[bad]:.3g})")
        C = F.transpose(0, 2, 1) @ F
        ne = len(self.tets)
        S = np.empty((ne, 3, 3))
        CC = np.empty((ne, 3, 3, 3, 3)) if tangent else None
        couplings = []
        for k, law in enumerate(self.laws):
            e = self._groups[k]
            pressure = None
            if self.element == "nodal_pressure_tet4":
                Jbar, V_a = self._nodal_J(k, J)
                p_a, pt_a = law.dU(Jbar)
                pressure = p_a[self.tets[e]].mean(axis=1)
                if tangent:
                    couplings.append(self._coupling(e, F[e], J[e], pt_a, V_a))
            S[e], c = stress_tangent(C[e], J[e], law, pressure=pressure, tangent=tangent)
            if tangent:
                CC[e] = c
        P = F @ S
        fe = self.vol[:, None, None] * (self.G @ P.transpose(0, 2, 1))  # V g_aJ P_iJ at [e, a, i]
        f = np.bincount((3 * self.tets[:, :, None] + np.arange(3)).ravel(), weights=fe.ravel(),
                        minlength=self.n_dof)
        K = None
        if tangent:
            FG = (F[:, None, :, :, None] * self.G[:, :, None, None, :]).reshape(ne, 12, 9)  # F_iM g_aJ, rows (a, i)
            geo = self.G @ S @ self.G.transpose(0, 2, 1)
            mat = (FG @ CC.reshape(ne, 9, 9) @ FG.transpose(0, 2, 1)).reshape(ne, 4, 3, 4, 3)  # [e, a, i, b, k]
            mat += geo[:, :, None, :, None] * np.eye(3)[None, None, :, None, :]  # g_a S g_b δ_ik
            mat *= self.vol[:, None, None, None, None]
            blocks = mat.transpose(0, 1, 3, 2, 4)
            K = self.pattern.matrix(self.pattern.scatter(blocks))
            for c in couplings:
                K = K + c
        if self.K_lin is not None:
            f = f + self.K_lin @ u
            if K is not None:
                K = K + self.K_lin
        return f, (K.tocsr() if K is not None else None)

    def _coupling(self, e: np.ndarray, F: np.ndarray, J: np.ndarray, pt_a: np.ndarray,
                  V_a: np.ndarray) -> sp.csr_matrix:
        """Dᵀ diag(U''(J̄_a) / V_a) D of the module docstring for the elements ``e`` of one law."""
        tets = self.tets[e]
        gx = np.einsum("eJi,eaJ->eai", np.linalg.inv(F), self.G[e])  # spatial gradients F⁻ᵀ g_a
        n, m = len(self.nodes), len(e)
        rows = np.broadcast_to(tets[:, :, None, None], (m, 4, 4, 3))
        cols = np.broadcast_to(3 * tets[:, None, :, None] + np.arange(3), (m, 4, 4, 3))
        vals = np.broadcast_to((self.vol[e] * J / 4.0)[:, None, None, None] * gx[:, None, :, :], (m, 4, 4, 3))
        D = sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(n, 3 * n))
        w = np.divide(pt_a, V_a, out=np.zeros(n), where=V_a > 0)
        return (D.T @ sp.diags(w) @ D).tocsr()
