"""Constraint stabilisation (CSM, Baumgarte 1972) of prescribed displacements — the third line of eq. 3.

The constraints are Aᵀu = u_c(t), where A selects the constrained degrees of freedom (the paper: "the
nodes that need to be constrained", the tibia and fibula caps). Instead of imposing them exactly, their
error e = Aᵀu − u_c obeys the critically damped equation

    ë + 2ω ė + ω² e = 0,    so that    e(t) = e(0) (1 + ω t) e^{−ω t}   when ė(0) = 0,

and the Lagrange multipliers L of M v̇ − A L = … are the reaction forces on the constrained nodes.
u_c ≡ 0 for balanced standing; a function of time gives a walking simulation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp

#: u_c(t) → (u_c, u̇_c, ü_c) at the constrained DOFs
Prescribed = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass
class CSMConstraints:
    dofs: np.ndarray  #: constrained DOF indices (node * 3 + component), sorted and unique
    omega: float = 1000.0  #: ω (s⁻¹); the paper uses 1000
    prescribed: Prescribed | None = None  #: None: u_c ≡ 0

    def __post_init__(self):
        self.dofs = np.unique(np.asarray(self.dofs, dtype=np.int64))
        if self.omega <= 0:
            raise ValueError(f"CSM ω must be positive, got {self.omega}")

    def targets(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.prescribed is None:
            z = np.zeros(len(self.dofs))
            return z, z, z
        return tuple(np.asarray(x, dtype=float) for x in self.prescribed(t))

    def A(self, n_dof: int) -> sp.csc_matrix:
        """The constraint matrix A (n_dof × n_constraints), a selection of unit columns."""
        m = len(self.dofs)
        return sp.csc_matrix((np.ones(m), (self.dofs, np.arange(m))), shape=(n_dof, m))

    def acceleration(self, u: np.ndarray, v: np.ndarray, t_next: float, h: float) -> np.ndarray:
        """Implicit (backward-Euler) CSM acceleration of the constrained DOFs over a step h to ``t_next``.

        With v₁ = v + h a and u₁ = u + h v + h² a, the stabilised constraint at t₁,
        a − ü_c + 2ω(v₁ − u̇_c) + ω²(u₁ − u_c) = 0, gives a in closed form.
        """
        b, bd, bdd = self.targets(t_next)
        w = self.omega
        uc, vc = u[self.dofs], v[self.dofs]
        return (bdd - 2 * w * (vc - bd) - w * w * (uc + h * vc - b)) / (1 + 2 * w * h + (w * h) ** 2)


@dataclass
class LinearConstraints:
    """General CSM constraints Aᵀu = u_c(t) with any sparse A (n_dof × m): ties, averages, rigid links.

    Unlike :class:`CSMConstraints` they cannot be eliminated; the integrator enforces them through the
    Schur complement Aᵀ S⁻¹ A (m × m), and their multipliers L give the constraint forces A L.
    """
    A: sp.spmatrix
    omega: float = 1000.0
    prescribed: Prescribed | None = None

    def __post_init__(self):
        self.A = sp.csc_matrix(self.A)
        if self.omega <= 0:
            raise ValueError(f"CSM ω must be positive, got {self.omega}")

    @property
    def m(self) -> int:
        return self.A.shape[1]

    def targets(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.prescribed is None:
            z = np.zeros(self.m)
            return z, z, z
        return tuple(np.asarray(x, dtype=float) for x in self.prescribed(t))

    def error(self, u: np.ndarray, t: float) -> np.ndarray:
        return self.A.T @ u - self.targets(t)[0]

    def acceleration_target(self, u: np.ndarray, v: np.ndarray, t_next: float, h: float) -> np.ndarray:
        """The value g that Aᵀa must take in a backward-Euler step (same closed form as for selections)."""
        b, bd, bdd = self.targets(t_next)
        w = self.omega
        Au, Av = self.A.T @ u, self.A.T @ v
        return (bdd - 2 * w * (Av - bd) - w * w * (Au + h * Av - b)) / (1 + 2 * w * h + (w * h) ** 2)


def fixed_nodes(nodes: np.ndarray, omega: float = 1000.0) -> CSMConstraints:
    """All three DOFs of ``nodes`` held at zero displacement."""
    nodes = np.asarray(nodes, dtype=np.int64)
    return CSMConstraints((3 * nodes[:, None] + np.arange(3)).ravel(), omega)


def csm_decay(t: np.ndarray, omega: float) -> np.ndarray:
    """Analytic constraint-error decay (1 + ωt) e^{−ωt} for e(0) = 1, ė(0) = 0."""
    t = np.asarray(t, dtype=float)
    return (1 + omega * t) * np.exp(-omega * t)
