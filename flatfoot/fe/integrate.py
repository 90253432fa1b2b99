"""Dynamic integration of eq. 3 with CSM constraints and implicit penalty contact, and the static equilibrium.

Equations (paper eq. 3, contact of eq. 4 added to the right-hand side):

    u̇ = v
    M v̇ − A L = −(K_ela u + K_vis v) + F_tendon + F_pen(u, z_g)
    ë + 2ω ė + ω² e = 0,  e = Aᵀu − u_c(t)                     (CSM, :mod:`flatfoot.fe.constraints`)
    M_g q̈ = F_g e₁ − B F_pen                                   (rigid ground block, :mod:`flatfoot.fe.contact`)

Scheme: backward Euler in the acceleration a = v̇ over a step h (v₁ = v + h a, u₁ = u + h v + h² a).
Its matrix S = M + h K_vis + h² K_ela is constant, so the free-DOF block S_ff is factorised once. The
constrained DOFs follow the CSM equation in closed form; L = (S a − r) on them are the reactions.
Contact is implicit and exact for the penalty law: with the contact-flexibility (Delassus) matrix
W = P S_ff⁻¹ Pᵀ over the candidate nodes' normal DOFs, computed once by block solves, each step is one
sparse solve plus a small dense active-set problem (:func:`flatfoot.fe.contact.solve_penalty`).
Backward Euler is unconditionally stable and dissipative: with damping the mechanical energy never
exceeds the initial energy plus the work of the external forces, which every step checks.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd
import scipy.sparse as sp

from flatfoot.fe import solvers
from flatfoot.fe.constraints import CSMConstraints, LinearConstraints
from flatfoot.fe.contact import Ground, PenaltyContact, penetration, solve_penalty, solve_static


class SimulationDiverged(RuntimeError):
    """The run produced NaN or energy out of nothing; the message says when and what."""


@dataclass
class Model:
    """Everything the integrator needs, in SI units."""
    nodes: np.ndarray  #: (n, 3) reference positions (m)
    K: sp.csr_matrix  #: K_ela (N/m)
    C: sp.csr_matrix  #: K_vis (N·s/m)
    M: sp.spmatrix | np.ndarray  #: consistent inertia matrix, or lumped nodal masses (n,) (kg)
    constraints: CSMConstraints
    f_ext: np.ndarray | None = None  #: constant external forces, e.g. tendon pulls (3n,) (N)
    contact: PenaltyContact | None = None
    ground: Ground | None = None
    linear: LinearConstraints | None = None  #: general constraints Aᵀu = u_c(t), besides the eliminated ones
    ramp_s: float = 0.0  #: tendon and ground forces rise smoothly from 0 over this time (0: applied at once)
    ground_B: np.ndarray | None = field(init=False, default=None)  #: (n_g, n_cand) :meth:`Ground.basis`
    ground_inertia: np.ndarray | None = field(init=False, default=None)  #: (n_g,) :meth:`Ground.masses`

    def __post_init__(self):
        n = 3 * len(self.nodes)
        if self.K.shape != (n, n) or self.C.shape != (n, n):
            raise ValueError(f"K and C must be {n} × {n} for {len(self.nodes)} nodes")
        if isinstance(self.M, np.ndarray) and self.M.ndim == 1:
            if self.M.shape != (len(self.nodes),) or (self.M <= 0).any():
                raise ValueError("lumped masses must be positive, one per node")
            self.M = sp.diags(np.repeat(self.M, 3)).tocsr()
        self.M = sp.csr_matrix(self.M)
        self.f_ext = np.zeros(n) if self.f_ext is None else np.asarray(self.f_ext, dtype=float)
        if self.linear is not None and self.linear.A.shape[0] != n:
            raise ValueError(f"the general constraint matrix A must have {n} rows")
        if (self.contact is None) != (self.ground is None):
            raise ValueError("contact and ground go together: give both or neither")
        if self.ramp_s < 0:
            raise ValueError(f"ramp_s must be ≥ 0, got {self.ramp_s}")
        if self.contact is not None:
            clash = np.intersect1d(self.contact.nodes, self.constraints.dofs // 3)
            if len(clash):
                raise ValueError(f"{len(clash)} contact candidate nodes are also constrained (e.g. node {clash[0]})")
            at = self.nodes[self.contact.nodes]
            self.ground_B, self.ground_inertia = self.ground.basis(at), self.ground.masses(at)

    def load_factor(self, t: float) -> float:
        """λ(t) ∈ [0, 1] multiplying the tendon and ground forces: the smoothstep 3τ² − 2τ³ of τ = t / ramp_s
        (its rate is zero at both ends, so the ramp itself excites no jump), 1 after the ramp."""
        if self.ramp_s <= 0 or t >= self.ramp_s:
            return 1.0
        tau = max(t, 0.0) / self.ramp_s
        return tau * tau * (3.0 - 2.0 * tau)

    @property
    def n_dof(self) -> int:
        return 3 * len(self.nodes)

    def normal_heights(self, u: np.ndarray) -> np.ndarray:
        """Height of every candidate node along the ground normal (m)."""
        idx = self.contact.nodes
        return (self.nodes[idx] + u.reshape(-1, 3)[idx]) @ self.ground.normal

    def plane_heights(self, s: "State") -> np.ndarray:
        """Height of the ground's surface under every candidate node in state ``s`` (m): Bᵀ q."""
        return self.ground_B.T @ s.ground_q

    def push(self, t: float) -> np.ndarray:
        """The force on the block's degrees of freedom at time ``t``: the ramped push on its height, no moment."""
        out = np.zeros(self.ground.n_dof)
        out[0] = self.load_factor(t) * self.ground.force_N
        return out


@dataclass
class State:
    t: float
    u: np.ndarray  #: displacements (3n,) (m)
    v: np.ndarray  #: velocities (3n,) (m/s)
    ground_z: float = 0.0  #: ground surface height along its normal at its pivot (m)
    ground_w: float = 0.0  #: ground velocity (m/s)
    contact_f: np.ndarray | None = None  #: penalty force per candidate node (N)
    reactions: np.ndarray | None = None  #: constraint forces L on the constrained DOFs (N)
    linear_L: np.ndarray | None = None  #: multipliers of the general constraints
    ground_tilt: np.ndarray = field(default_factory=lambda: np.zeros(0))  #: (θ₁, θ₂) of a rotating ground (rad)
    ground_tilt_rate: np.ndarray = field(default_factory=lambda: np.zeros(0))  #: their rates (rad/s)

    @property
    def ground_q(self) -> np.ndarray:
        """The ground's degrees of freedom: its height, then its rotations if it rotates."""
        return np.r_[self.ground_z, self.ground_tilt]

    @property
    def ground_qdot(self) -> np.ndarray:
        return np.r_[self.ground_w, self.ground_tilt_rate]

    def ground_tilt_deg(self) -> float:
        """The ground's rotation from its start orientation (degrees)."""
        return float(np.degrees(np.arctan(np.linalg.norm(self.ground_tilt)))) if len(self.ground_tilt) else 0.0

    def reaction_forces(self, constraints: CSMConstraints, n_nodes: int,
                        linear: LinearConstraints | None = None) -> np.ndarray:
        """Constraint force per node (n, 3): L on the eliminated DOFs plus A L of the general constraints."""
        out = np.zeros(3 * n_nodes)
        out[constraints.dofs] = self.reactions
        if linear is not None and self.linear_L is not None:
            out += linear.A @ self.linear_L
        return out.reshape(-1, 3)


@dataclass
class History:
    """One row per recorded step; forces in N, energies in J, lengths in m."""
    columns: tuple = ("t_s", "ground_force_N", "contact_force_N", "reaction_normal_N", "kinetic_J", "strain_J",
                      "contact_J", "external_work_J", "max_penetration_m", "n_contact", "ground_height_m",
                      "constraint_error_m", "ground_tilt_deg")
    rows: list = field(default_factory=list)

    def array(self) -> np.ndarray:
        return np.array(self.rows, dtype=float).reshape(-1, len(self.columns))

    def frame(self):
        return pd.DataFrame(self.array(), columns=list(self.columns))

    def __getitem__(self, name: str) -> np.ndarray:
        return self.array()[:, self.columns.index(name)]


@dataclass
class Stepper:
    """The factorised step matrix and contact flexibility for one model and one step size."""
    model: Model
    h: float
    factor: solvers.Factor
    free: np.ndarray
    S_fc: sp.csr_matrix  #: free rows, constrained columns of S
    S_c: sp.csr_matrix  #: constrained rows of S (for the reactions)
    P: sp.csr_matrix | None  #: (n_cand, n_free) normal-DOF selection
    Zt: np.ndarray | None  #: (S_ff⁻¹ Pᵀ)ᵀ, one row per candidate, kept when it fits in memory
    W: np.ndarray | None  #: P S_ff⁻¹ Pᵀ
    setup_s: dict
    lin: "Projection | None" = None  #: the general constraints' Schur complement
    #: W's columns formed on demand when there are too many candidates for a dense W (then ``W`` is None)
    columns: "FlexibilityColumns | None" = None


@dataclass
class Projection:
    """General constraints A_fᵀ a = g on the free DOFs: Y = S_ff⁻¹ A_f, Q = A_fᵀ Y (dense m × m).

    For a right-hand side r: a = S_ff⁻¹ r + Y Q⁻¹ (g − A_fᵀ S_ff⁻¹ r), the multipliers L = Q⁻¹(…).
    """
    A_f: sp.csc_matrix
    A_c: sp.csc_matrix
    Y: np.ndarray
    Q_inv: np.ndarray
    AtZ: np.ndarray | None = None  #: A_fᵀ S_ff⁻¹ Pᵀ (m × n_cand), with contact

    def project(self, z: np.ndarray) -> np.ndarray:
        """Z̃ = (I − Y Q⁻¹ A_fᵀ) Z: solutions S_ff⁻¹ r (columns of ``z``) made to satisfy A_fᵀ a = 0."""
        return z - self.Y @ (self.Q_inv @ (self.A_f.T @ z))

    def correct(self, a_r: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        L = self.Q_inv @ (g - self.A_f.T @ a_r)
        return a_r + self.Y @ L, L


def _projection(factor: solvers.Factor, linear: LinearConstraints, free: np.ndarray, c: np.ndarray) -> Projection:
    A = linear.A.tocsr()
    A_f, A_c = A[free].tocsc(), A[c].tocsc()
    Y = factor.solve(A_f.toarray())
    Y = Y.reshape(len(free), -1)
    Q = A_f.T @ Y
    return Projection(A_f, A_c, Y, np.linalg.inv(0.5 * (Q + Q.T)))


def _project_contact(lin: Projection, Zt: np.ndarray | None, W: np.ndarray, P: sp.csr_matrix):
    """Contact flexibility under the general constraints: Z̃ = (I − Y Q⁻¹ A_fᵀ) Z, W̃ = P Z̃."""
    if Zt is None:
        raise ValueError("general constraints with contact need the flexibility Z kept in memory")
    lin.AtZ = (lin.A_f.T @ Zt.T)  # m × n_cand
    corr = lin.Q_inv @ lin.AtZ  # m × n_cand
    Zt_new = Zt - corr.T @ lin.Y.T
    W_new = W - (P @ lin.Y) @ corr
    return Zt_new, 0.5 * (W_new + W_new.T)


def normal_selection(model: Model, free: np.ndarray) -> sp.csr_matrix:
    """P (n_cand × len(free)): each candidate's displacement along the ground normal from the free DOFs (any object
    with ``n_dof``, ``contact`` and ``ground`` serves as ``model``)."""
    pos = np.full(model.n_dof, -1, dtype=np.int64)
    pos[free] = np.arange(len(free))
    nodes, normal = model.contact.nodes, model.ground.normal
    cols = pos[(3 * nodes[:, None] + np.arange(3)).ravel()]
    rows = np.repeat(np.arange(len(nodes)), 3)
    vals = np.tile(normal, len(nodes))
    keep = vals != 0
    return sp.csr_matrix((vals[keep], (rows[keep], cols[keep])), shape=(len(nodes), len(free)))


def flexibility(factor: solvers.Factor, P: sp.csr_matrix, keep_Z: bool, block: int = 256):
    """W = P A⁻¹ Pᵀ by block solves, and Zᵀ = (A⁻¹ Pᵀ)ᵀ row by row if ``keep_Z``."""
    n_c = P.shape[0]
    W = np.empty((n_c, n_c))
    Zt = np.empty((n_c, P.shape[1])) if keep_Z else None
    PT = P.T.tocsc()
    for j in range(0, n_c, block):
        cols = factor.solve(PT[:, j:j + block].toarray())
        W[:, j:j + block] = P @ cols
        if keep_Z:
            Zt[j:j + block] = cols.T
    return 0.5 * (W + W.T), Zt


class FlexibilityColumns:
    """Columns of the contact flexibility W = P A⁻¹ Pᵀ (or of G = P K_ff⁻¹ Pᵀ), formed on demand and kept: a column
    costs one solve with the factorised A, and a contact patch needs only the columns of the nodes that are or were
    in it, so the cost grows with the patch, not with the number of candidates. ``project``: maps the solutions
    A⁻¹ Pᵀ onto the general constraints (:meth:`Projection.project`), or None."""
    def __init__(self, factor: solvers.Factor, P: sp.csr_matrix, project=None, block: int = 256):
        self.factor, self.P, self.PT, self.project, self.block = factor, P, P.T.tocsc(), project, block
        self.where = np.full(P.shape[0], -1)  # each candidate's column in ``data``, −1 if not formed yet
        self.data = np.zeros((P.shape[0], 0))

    def __call__(self, idx: np.ndarray) -> np.ndarray:
        """W[:, idx] (n_cand, len(idx))."""
        new = idx[self.where[idx] < 0]
        for j in range(0, len(new), self.block):
            cols = new[j:j + self.block]
            Z = self.factor.solve(self.PT[:, cols].toarray()).reshape(self.P.shape[1], len(cols))
            if self.project is not None:
                Z = self.project(Z)
            self.where[cols] = self.data.shape[1] + np.arange(len(cols))
            self.data = np.hstack([self.data, self.P @ Z])
        return self.data[:, self.where[idx]]

    @property
    def n_formed(self) -> int:
        return self.data.shape[1]


def make_stepper(model: Model, h: float, backend: str | None = None, max_Z_bytes: float = 2e9,
                 max_dense_candidates: int = 20_000, n_steps: int | None = None) -> Stepper:
    """Factorise S_ff = (M + h K_vis + h² K_ela)_ff and, with contact, the flexibility W (one-off costs).

    Without general constraints W may instead be formed column by column on demand (:class:`FlexibilityColumns`):
    then each step solves once more for the contact forces' response. That is chosen above
    ``max_dense_candidates`` candidates (a dense W of 20,000 is 3.2 GB), or when the run is short for its
    candidates: a dense W costs one (block) solve per candidate, the columns on demand about ten per step (measured:
    a block solve costs a quarter of a single one), so with ``n_steps`` known, above 10 × ``n_steps`` candidates.
    Default foot, converged profile: 7,649 candidates, 50 steps; the 10× benchmark mesh: 2,542 and 1,000."""
    t0 = time.perf_counter()
    S = (model.M + h * model.C + (h * h) * model.K).tocsr()
    free = np.setdiff1d(np.arange(model.n_dof), model.constraints.dofs)
    factor = solvers.factorize(S[free][:, free], backend)
    t1 = time.perf_counter()
    P = W = Zt = None
    c = model.constraints.dofs
    lin = _projection(factor, model.linear, free, c) if model.linear is not None else None
    lazy = None
    if model.contact is not None:
        P = normal_selection(model, free)
        if lin is None and (P.shape[0] > max_dense_candidates or (n_steps is not None and P.shape[0] > 10 * n_steps)):
            lazy = FlexibilityColumns(factor, P)
        else:
            W, Zt = flexibility(factor, P, keep_Z=lin is not None or len(free) * P.shape[0] * 8 <= max_Z_bytes)
            if lin is not None:
                Zt, W = _project_contact(lin, Zt, W, P)
    t2 = time.perf_counter()
    return Stepper(model, h, factor, free, S[free][:, c].tocsr(), S[c].tocsr(), P, Zt, W,
                   {"factorisation_s": t1 - t0, "flexibility_s": t2 - t1, "flexibility_solve_s": factor.solve_s}, lin,
                   lazy)


def _same_matrix(a: sp.spmatrix, b: sp.spmatrix) -> bool:
    return a is b or (a.shape == b.shape and (a != b).nnz == 0)


def reusable(st: Stepper, model: Model, h: float) -> bool:
    """Whether ``st``'s factorised S_ff and contact flexibility are exactly those :func:`make_stepper` would build
    for ``model`` and ``h``: same step, same M, K_vis, K_ela, the same constrained DOFs, contact candidates and
    ground normal, and no general constraints. The penalty stiffness, the forces, the ramp, the ground's mass and
    CSM's ω enter each step, not S_ff, so models differing only in those share one stepper."""
    m = st.model
    if m is model:
        return st.h == h
    return (st.h == h and model.linear is None and m.linear is None
            and np.array_equal(m.constraints.dofs, model.constraints.dofs)
            and (m.contact is None) == (model.contact is None)
            and (m.contact is None or (np.array_equal(m.contact.nodes, model.contact.nodes)
                                       and np.array_equal(m.ground.normal, model.ground.normal)))
            and _same_matrix(m.M, model.M) and _same_matrix(m.C, model.C) and _same_matrix(m.K, model.K))


class StepperCache:
    """Steppers reused for models that share their step matrix (:func:`reusable`): a sensitivity study of p_coef,
    the body weight, the ramp or ω factorises once. It keeps the first stepper it builds (a study's base run) and
    the last other one, so memory stays at two factorisations and flexibilities. ``get`` returns the stepper bound to
    the model asked for, with zero set-up times when it was reused (``setup_s["reused"]``)."""
    def __init__(self):
        self._first: Stepper | None = None
        self._last: Stepper | None = None
        self.hits = 0

    def get(self, model: Model, h: float, backend: str | None = None) -> Stepper:
        for st in (self._first, self._last):
            if st is not None and reusable(st, model, h):
                self.hits += 1
                return replace(st, model=model, setup_s={"factorisation_s": 0.0, "flexibility_s": 0.0,
                                                         "flexibility_solve_s": st.factor.solve_s, "reused": True})
        st = make_stepper(model, h, backend)
        if self._first is None:
            self._first = st
        else:
            self._last = st
        return st


def initial_state(model: Model) -> State:
    n = model.n_dof
    state = State(0.0, np.zeros(n), np.zeros(n))
    if model.ground is not None:
        z0 = model.ground.height_m
        state.ground_z = float(model.normal_heights(state.u).min()) if z0 is None else float(z0)
        state.contact_f = np.zeros(len(model.contact.nodes))
        state.ground_tilt = state.ground_tilt_rate = np.zeros(model.ground.n_dof - 1)
    state.reactions = np.zeros(len(model.constraints.dofs))
    if model.linear is not None:
        state.linear_L = np.zeros(model.linear.m)
    return state


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """a · b without BLAS. Measured on the default foot: after a BLAS dot product of two long vectors, the next
    PARDISO solve took 23–26 ms instead of 7 ms (2 cores), so the time loop keeps BLAS out of its vector sums."""
    return float(np.einsum("i,i->", a, b))


def energies(model: Model, s: State) -> tuple[float, float, float]:
    """(kinetic, strain, contact) energy in J; kinetic includes the ground block."""
    kinetic = 0.5 * _dot(s.v, model.M @ s.v)
    if model.ground is not None:
        kinetic += 0.5 * float(model.ground_inertia @ s.ground_qdot ** 2)
    strain = 0.5 * _dot(s.u, model.K @ s.u)
    contact = 0.0
    if model.contact is not None:
        d = penetration(model.normal_heights(s.u), model.plane_heights(s))
        contact = 0.5 * float(np.sum(model.contact.k_N_per_m * d * d))
    return float(kinetic), float(strain), contact


def step(st: Stepper, s: State, active: np.ndarray | None = None) -> tuple[State, np.ndarray | None]:
    """One backward-Euler step from ``s``; returns the new state and the contact active set."""
    m, h, free, c = st.model, st.h, st.free, st.model.constraints.dofs
    t1 = s.t + h
    u_star = s.u + h * s.v
    a = np.empty(m.n_dof)
    a[c] = m.constraints.acceleration(s.u, s.v, t1, h)
    lam = m.load_factor(t1)
    r = lam * m.f_ext - m.K @ u_star - m.C @ s.v
    rhs = r[free] - st.S_fc @ a[c] if len(c) else r[free]
    a0 = st.factor.solve(rhs)
    L = None
    if st.lin is not None:
        g = m.linear.acceleration_target(s.u, s.v, t1, h) - (st.lin.A_c.T @ a[c] if len(c) else 0.0)
        a0, L = st.lin.correct(a0, g)
    f = None
    q, w_q = s.ground_q, s.ground_qdot
    if m.contact is not None:
        g, B, inv_m = m.ground, m.ground_B, 1.0 / m.ground_inertia
        x0 = m.nodes[m.contact.nodes] @ g.normal + st.P @ (u_star[free] + h * h * a0)
        q_star = q + h * w_q
        push = m.push(t1)
        cvec = B.T @ (q_star + h * h * inv_m * push) - x0
        if st.columns is None:
            H = (h * h) * (st.W + (B.T * inv_m) @ B)
        else:
            def H(idx):  # H[:, idx] from W's columns
                return (h * h) * (st.columns(idx) + B.T @ (inv_m[:, None] * B[:, idx]))
        f, active, _ = solve_penalty(cvec, m.contact.k_N_per_m, H, active)
        if L is not None:
            L = L - st.lin.Q_inv @ (st.lin.AtZ @ f)
        if st.Zt is None:
            a[free] = a0 + st.factor.solve(st.P.T @ f)
        else:  # Z f: read only the active rows when few are active, else one BLAS pass without a copy
            on = np.flatnonzero(f)
            a[free] = a0 + (f[on] @ st.Zt[on] if 4 * len(on) < len(f) else f @ st.Zt)
        a_q = inv_m * (push - B @ f)
        w_q = w_q + h * a_q
        q = q_star + h * h * a_q
    else:
        a[free] = a0
    v = s.v + h * a
    u = u_star + h * h * a
    reactions = (st.S_c @ a - r[c]) if len(c) else np.zeros(0)
    if L is not None and len(c):
        reactions = reactions - st.lin.A_c @ L  # the general constraints' force on these DOFs is not a support's
    return State(t1, u, v, float(q[0]), float(w_q[0]), f, reactions, L, q[1:], w_q[1:]), active


def simulate(model: Model, dt: float, t_end: float, record_every: int = 1, progress: bool = True,
             backend: str | None = None, stepper: Stepper | None = None,
             initial: State | None = None) -> tuple[State, History, dict]:
    """Integrate from ``initial`` (default: rest, ground touching) to ``t_end`` with step ``dt``.

    Returns (final state, history, timings).
    Raises :class:`SimulationDiverged` on NaN or when the mechanical energy exceeds the initial
    energy plus the external work (impossible for this dissipative scheme unless something broke).
    """
    if dt <= 0 or t_end <= 0:
        raise ValueError(f"dt and t_end must be positive (got dt={dt}, t_end={t_end})")
    if model.M.nnz == 0:
        raise ValueError("the model has no mass matrix (a static model): use static_equilibrium")
    t_start = time.perf_counter()
    if stepper is not None and stepper.model is not model:
        if not reusable(stepper, model, dt):
            raise ValueError("the stepper given was built for another step matrix or step size (see reusable)")
        stepper = replace(stepper, model=model)
    n_steps = int(round(t_end / dt))
    st = stepper or make_stepper(model, dt, backend, n_steps=n_steps)
    s = initial if initial is not None else initial_state(model)
    hist = History()
    work = 0.0
    e0 = sum(energies(model, s))
    active = None
    last_print = time.perf_counter()

    def record(s: State):
        kin, strain, con = energies(model, s)
        f = s.contact_f if s.contact_f is not None else np.zeros(0)
        heights = model.normal_heights(s.u) if model.contact is not None else np.zeros(0)
        d = penetration(heights, model.plane_heights(s)) if model.contact is not None else np.zeros(0)
        normal = model.ground.normal if model.ground is not None else np.array([0.0, 0.0, 1.0])
        reaction_n = float(s.reaction_forces(model.constraints, len(model.nodes)).sum(axis=0) @ normal)  # supports
        err = float(np.abs(s.u[model.constraints.dofs] - model.constraints.targets(s.t)[0]).max()) \
            if len(model.constraints.dofs) else 0.0  # max |Aᵀu − u_c|
        if model.linear is not None:
            err = max(err, float(np.abs(model.linear.error(s.u, s.t)).max()))
        push = model.ground.force_N * model.load_factor(s.t) if model.ground else 0.0
        hist.rows.append((s.t, push, float(f.sum()), reaction_n, kin, strain, con, work,
                          float(d.max()) if len(d) else 0.0, int((f > 0).sum()), s.ground_z, err,
                          s.ground_tilt_deg()))
        return kin + strain + con

    record(s)
    t_steps = time.perf_counter()
    for k in range(1, n_steps + 1):
        new, active = step(st, s, active)
        du = new.u - s.u
        lam = 0.5 * (model.load_factor(s.t) + model.load_factor(new.t))  # the forces' mean over the step
        work += lam * _dot(model.f_ext, du)
        if model.ground is not None:
            work += lam * model.ground.force_N * (new.ground_z - s.ground_z)
        if len(model.constraints.dofs):
            work += float(new.reactions @ du[model.constraints.dofs])
        if model.linear is not None:
            work += _dot(model.linear.A @ new.linear_L, du)
        s = new
        if not (np.isfinite(s.u).all() and np.isfinite(s.v).all()):
            raise SimulationDiverged(f"NaN or infinite displacement at t = {s.t:.6g} s (step {k}); "
                                     "reduce dt or check the model")
        if k % record_every == 0 or k == n_steps:
            energy = record(s)
            if energy > e0 + work + 1e-9 * max(1.0, abs(work)) + 1e-12:
                raise SimulationDiverged(f"energy grows at t = {s.t:.6g} s (step {k}): {energy:.6g} J > initial "
                                         f"{e0:.6g} J + external work {work:.6g} J")
        if progress and time.perf_counter() - last_print > 2.0:
            last_print = time.perf_counter()
            print(f"  t = {s.t * 1e3:7.2f} ms  ({k}/{n_steps} steps)", file=sys.stderr, flush=True)
    solves_before = st.setup_s.get("flexibility_solve_s", 0.0)
    timings = dict(st.setup_s, steps_s=time.perf_counter() - t_steps, total_s=time.perf_counter() - t_start,
                   step_solves_s=st.factor.solve_s - solves_before, n_steps=n_steps, solver=st.factor.name)
    return s, hist, timings


def static_equilibrium(model: Model, backend: str | None = None, factor: solvers.Factor | None = None) -> State:
    """The state where K_ela u = F_tendon + F_pen + A L and the ground is in balance (B F_pen = the push: force,
    and for a rotating ground no moment about its pivot).

    Unknowns: the free displacements, the contact forces and the ground's degrees of freedom; the constrained DOFs
    take their prescribed values at t = 0. Contact is solved on the condensed flexibility G = P K_ff⁻¹ Pᵀ
    (:func:`flatfoot.fe.contact.solve_static`). Only the columns of G of nodes that are or were active are formed
    (one solve each; the activity test needs G f, and f is zero off the active set), so the cost
    grows with the contact patch, not with the number of candidate nodes. ``factor``: K_ff already factorised
    (:func:`stiffness_factor`), when several equilibria of one K are solved.
    """
    n, c = model.n_dof, model.constraints.dofs
    free = np.setdiff1d(np.arange(n), c)
    K = model.K.tocsr()
    factor = factor or solvers.factorize(K[free][:, free], backend)
    u = np.zeros(n)
    u[c] = model.constraints.targets(0.0)[0]
    rhs = model.f_ext[free] - (K[free][:, c] @ u[c] if len(c) else 0.0)
    u0 = factor.solve(rhs)
    lin = L = None
    if model.linear is not None:
        lin = _projection(factor, model.linear, free, c)
        b = model.linear.targets(0.0)[0] - (lin.A_c.T @ u[c] if len(c) else 0.0)
        u0, L = lin.correct(u0, b)
    state = State(0.0, u, np.zeros(n))
    if model.contact is None:
        u[free] = u0
    else:
        P = normal_selection(model, free)
        PT = P.T.tocsc()

        def projected(z):  # under general constraints, Projection.project (as _project_contact does for Z)
            return z if lin is None else lin.project(z)

        columns = FlexibilityColumns(factor, P, projected)  # G's columns, for the nodes that are or were active
        k, B = model.contact.k_N_per_m, model.ground_B
        x0 = model.nodes[model.contact.nodes] @ model.ground.normal + P @ u0
        f, q, _ = solve_static(columns, x0, k, B, model.push(np.inf))
        z_f = factor.solve(PT @ f)  # K_ff⁻¹ Pᵀ f
        u[free] = u0 + projected(z_f[:, None])[:, 0]
        state.ground_z, state.ground_tilt, state.contact_f = float(q[0]), q[1:], f
        if L is not None:
            L = L - lin.Q_inv @ (lin.A_f.T @ z_f)
    state.reactions = (K[c] @ u - model.f_ext[c]) if len(c) else np.zeros(0)
    if L is not None:
        state.linear_L = L
        if len(c):
            state.reactions = state.reactions - lin.A_c @ L
    return state


def stiffness_factor(model: Model, backend: str | None = None) -> solvers.Factor:
    """K_ela's free block factorised, for :func:`static_equilibrium` of models that share K and the constraints."""
    free = np.setdiff1d(np.arange(model.n_dof), model.constraints.dofs)
    return solvers.factorize(model.K.tocsr()[free][:, free], backend)
