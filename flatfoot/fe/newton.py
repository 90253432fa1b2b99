"""Static equilibrium of a large-deformation body by Newton–Raphson with line search and load stepping.

Unknowns: the free displacements u and, when the ground is driven by a force, its degrees of freedom q
(:class:`flatfoot.fe.contact.Ground`: height, and two small rotations if it rotates). At load factor λ the total
potential energy is

    Π(u, q) = Ψ(u) − λ f_extᵀu + ½ Σ_i k_i ⟨δ_i⟩² − λ pushᵀq,      δ_i = (Bᵀq)_i − n·(X_i + u_i)

(Ψ the body's stored energy, :class:`flatfoot.fe.large_strain.Body`; k_i the penalty stiffness of candidate i,
⟨·⟩ = max(0, ·)). Its gradient is the residual r = [f_int − λ f_ext − N F; B F − λ push], F_i = k_i ⟨δ_i⟩ the
contact forces, N the normals' columns; its Hessian is diag(K_T, 0) + Cᵀ diag(k_i [δ_i ≥ 0]) C with C's row i
= [n on node i's DOFs, −B_i on q] — symmetric, so a sparse Cholesky factorisation serves every iteration. A ground
whose q is prescribed (an indentation test) keeps only the u part, with q = λ q_end. For a translating ground
driven by a force, the step's contact set is not taken from the touching nodes but solved for the linearised body
(:func:`_contact_step`).

Each Newton step is damped by a backtracking line search on the energy (:func:`_line_search`); an element that
would turn inside out counts as an energy rise. Load steps are cut in half when an increment does not converge in
``max_iter`` iterations. Converged when ‖r‖ ≤ ``tol`` × the load's scale (the external force, the push, and the
reactions at the prescribed DOFs). SI units.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from flatfoot.fe import solvers
from flatfoot.fe.contact import Ground, PenaltyContact, solve_static
from flatfoot.fe.integrate import FlexibilityColumns, normal_selection
from flatfoot.fe.large_strain import Body, InvertedElement


class NotConverged(RuntimeError):
    """Newton's method did not reach the tolerance, even with the smallest load increment allowed."""


@dataclass
class StaticProblem:
    body: Body
    f_ext: np.ndarray | None = None  #: external force at full load (3n,) (N)
    fixed_dofs: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  #: prescribed DOFs
    fixed_values: np.ndarray | None = None  #: their displacements at full load (m); None: zero
    contact: PenaltyContact | None = None
    ground: Ground | None = None
    ground_q: np.ndarray | None = None  #: prescribed ground q at full load; None: driven by ground.force_N

    def __post_init__(self):
        n = self.body.n_dof
        self.f_ext = np.zeros(n) if self.f_ext is None else np.asarray(self.f_ext, float)
        self.fixed_dofs = np.asarray(self.fixed_dofs, np.int64)
        self.fixed_values = np.zeros(len(self.fixed_dofs)) if self.fixed_values is None \
            else np.asarray(self.fixed_values, float)
        if (self.contact is None) != (self.ground is None):
            raise ValueError("contact and ground go together: give both or neither")
        self.free = np.setdiff1d(np.arange(n), self.fixed_dofs)
        if self.contact is not None:
            X = self.body.nodes[self.contact.nodes]
            self.B = self.ground.basis(X)  # (n_g, n_c)
            self.X_n = X @ self.ground.normal
            self.n_g = self.ground.n_dof if self.ground_q is None else 0
        else:
            self.n_g = 0
        self.P = None  #: the candidates' normal displacement from the free DOFs, formed when first needed

    @property
    def n_dof(self) -> int:
        return self.body.n_dof

    def push(self) -> np.ndarray:
        out = np.zeros(self.ground.n_dof)
        out[0] = self.ground.force_N
        return out

    def touching_q(self) -> np.ndarray:
        """The ground touching the lowest candidate, level (q at λ = 0)."""
        return np.r_[self.X_n.min(), np.zeros(self.ground.n_dof - 1)]


@dataclass
class NewtonResult:
    u: np.ndarray  #: (3n,) m
    q: np.ndarray  #: the ground's degrees of freedom (empty without contact)
    contact_f: np.ndarray  #: (n_c,) N
    reactions: np.ndarray  #: at the prescribed DOFs: f_int − f_ext (N)
    iterations: int  #: Newton iterations in all
    residual_rel: float  #: the last ‖r‖ over the load's scale
    log: list[dict]  #: one row per iteration: step, load factor, iteration, residual, line-search step
    load_steps: int
    run_time_s: float
    #: per converged increment: λ, the reactions (at ``fixed_dofs``) and their sum (3,) (N), the contact force (N)
    curve: list[dict] = field(default_factory=list)
    factorisations: int = 0  #: sparse factorisations (the other solves reuse the last one, :class:`_LinearSolver`)


def _contact_state(pb: StaticProblem, u: np.ndarray, q: np.ndarray):
    """Penetrations δ (n_c,) and forces F = k ⟨δ⟩."""
    x_n = pb.X_n + u.reshape(-1, 3)[pb.contact.nodes] @ pb.ground.normal
    delta = pb.B.T @ q - x_n
    return delta, pb.contact.k_N_per_m * np.maximum(delta, 0.0)


def _residual(pb: StaticProblem, u: np.ndarray, q: np.ndarray, lam: float, tangent: bool):
    """(r_u full (3n,), r_q (n_g,), K_T or None, δ, F)."""
    f_int, K = pb.body.evaluate(u, tangent=tangent)
    r_u = f_int - lam * pb.f_ext
    r_q = np.zeros(pb.n_g)
    delta = F = None
    if pb.contact is not None:
        delta, F = _contact_state(pb, u, q)
        np.add.at(r_u.reshape(-1, 3), pb.contact.nodes, -F[:, None] * pb.ground.normal)
        if pb.n_g:
            r_q = pb.B @ F - lam * pb.push()
    return r_u, r_q, K, delta, F


def _gradient(pb: StaticProblem, r_u: np.ndarray, r_q: np.ndarray) -> np.ndarray:
    """The residual over [u (3n), q (all of the ground's DOFs)]: zero on a prescribed ground's q."""
    n_q = pb.ground.n_dof if pb.contact is not None else 0
    return np.r_[r_u, r_q] if pb.n_g else np.r_[r_u, np.zeros(n_q)]


def _energy(pb: StaticProblem, u: np.ndarray, q: np.ndarray, lam: float) -> float:
    W = pb.body.energy(u)
    if not np.isfinite(W):
        return np.inf
    W -= lam * float(pb.f_ext @ u)
    if pb.contact is not None:
        delta, F = _contact_state(pb, u, q)
        W += 0.5 * float(F @ np.maximum(delta, 0.0))
        if pb.n_g:
            W -= lam * float(pb.push() @ q)
    return W


def _hessian(pb: StaticProblem, K: sp.csr_matrix, active: np.ndarray | None) -> sp.csr_matrix:
    """The Hessian of Π over [u (3n), q (all of the ground's DOFs)] with the candidates ``active`` (bool) in
    contact (module docstring)."""
    n = pb.body.n_dof
    if pb.contact is None:
        return K
    n_q = pb.ground.n_dof
    C, on = _gap_rows(pb, active)
    A = sp.block_diag([K, sp.csr_matrix((n_q, n_q))], format="csr") + C.T @ sp.diags(pb.contact.k_N_per_m[on]) @ C
    # a tiny stiffness on q keeps a ground with too few contacts (its rotations) factorisable
    return (A + sp.diags(np.r_[np.zeros(n), np.full(n_q, 1e-9 * float(pb.contact.k_N_per_m.max()))])).tocsr()


def _gap_rows(pb: StaticProblem, active: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """C (m × (3n + n_q)), the rows −∂δ_i/∂[u, q] = [n on node i, −B_i] of the ``active`` candidates, and their
    indices."""
    n, n_q = pb.body.n_dof, pb.ground.n_dof
    on = np.flatnonzero(active)
    nodes = pb.contact.nodes[on]
    m = len(on)
    rows = np.repeat(np.arange(m), 3 + n_q)
    cols = np.c_[3 * nodes[:, None] + np.arange(3), n + np.tile(np.arange(n_q), (m, 1))]
    vals = np.c_[np.tile(pb.ground.normal, (m, 1)), -pb.B[:, on].T]
    return sp.csr_matrix((vals.ravel(), (rows, cols.ravel())), shape=(m, n + n_q)), on


def _newton_step(pb, K, g_full, delta, unknown, given, change, linear):
    """The Newton step on the unknowns with the touching candidates (δ ≥ 0) in contact, and the gradient it
    answers (with the prescribed values' change carried through the tangent)."""
    H = _hessian(pb, K, delta >= 0.0 if pb.contact is not None else None)
    g = g_full[unknown] + (H[unknown][:, given] @ change if change.any() else 0.0)
    return -linear.solve(H[unknown][:, unknown], g), g


def _contact_step(pb: StaticProblem, K: sp.csr_matrix, r_u: np.ndarray, delta: np.ndarray, F: np.ndarray,
                  q: np.ndarray, lam: float, linear: "_LinearSolver") -> np.ndarray:
    """The Newton step of a force-driven ground with its contact solved exactly for the linearised body.

    Linearised at the current state, the body is K_T Δu = −(f_int − λ f_ext) + N F' with the new contact forces
    F' = k ⟨Bᵀq' − x_n − Nᵀ Δu⟩ and the ground's balance B F' = λ push: the linear static contact problem of
    :func:`flatfoot.fe.contact.solve_static`, on the flexibility G = Nᵀ K_T⁻¹ N of the candidates that are or were
    in contact (:class:`flatfoot.fe.integrate.FlexibilityColumns`). A step whose model had only the touching nodes
    in contact lets the ground overshoot into the rest of the sole, and the line search then creeps; this step
    knows which candidates it brings into contact. Returns the step on [u_free, q], or None where the body alone is
    not stable (a loaded, pre-stressed foot needs the ground's support: K_T without the contact springs is then
    indefinite), and the caller takes the step of the touching set instead, as from then on."""
    free = pb.free
    if not linear.body_alone_stable:
        return None
    try:
        factor = solvers.factorize(K[free][:, free], linear.backend)
    except Exception:  # noqa: BLE001 - pardiso's zero-pivot error has no importable base class of its own
        linear.body_alone_stable = False
        return None
    linear.factorisations += 1
    r_body = r_u.copy()
    np.add.at(r_body.reshape(-1, 3), pb.contact.nodes, F[:, None] * pb.ground.normal)  # without the contact forces
    du0 = factor.solve(-r_body[free])
    if pb.P is None:
        pb.P = normal_selection(pb, free)
    x_n = pb.B.T @ q - delta + pb.P @ du0  # the candidates' heights after the body's own step
    f, q_new, _ = solve_static(FlexibilityColumns(factor, pb.P), x_n, pb.contact.k_N_per_m, pb.B, lam * pb.push())
    du = du0 + factor.solve(pb.P.T @ f)
    return np.r_[du, q_new - q]


def _split(pb: StaticProblem) -> tuple[np.ndarray, np.ndarray]:
    """Indices into [u, q] of the unknowns and of the prescribed values."""
    n = pb.body.n_dof
    q = n + np.arange(pb.ground.n_dof) if pb.contact is not None else np.zeros(0, np.int64)
    if pb.n_g:
        return np.r_[pb.free, q], pb.fixed_dofs
    return pb.free, np.r_[pb.fixed_dofs, q]


def solve(pb: StaticProblem, steps: int = 4, tol: float = 1e-8, max_iter: int = 30, max_halvings: int = 12,
          min_increment: float = 1.0 / 1024, u0: np.ndarray | None = None, q0: np.ndarray | None = None,
          start_load: float = 0.0, log=None, backend: str | None = None, adapt: bool = True,
          max_step_m: float = np.inf) -> NewtonResult:
    """Equilibrium at full load by load increments from ``start_load`` (module docstring).

    The first increment is 1/``steps`` of the way; with ``adapt``, an increment that converged in at most 6
    iterations makes the next one twice as long (a strain-stiffening tissue is soft at rest, so the first increments
    must be short and the later ones need not be), one that does not converge is halved and tried again.
    ``u0``, ``q0``: the state at ``start_load`` (default: undeformed, the ground touching the lowest candidate).
    ``log``: called with one line of text per Newton iteration (progress), e.g. ``print``. ``max_step_m``: no node
    moves further in one iteration (:func:`_line_search`).
    Raises :class:`NotConverged` with the last residual when an increment cannot be converged."""
    t0 = time.perf_counter()
    n = pb.body.n_dof
    u = np.zeros(n) if u0 is None else np.asarray(u0, float).copy()
    if pb.contact is None:
        q = np.zeros(0)
    elif q0 is not None:
        q = np.asarray(q0, float).copy()
    else:
        q = pb.touching_q()
    q_start = q.copy()
    rows, curve, total = [], [], 0
    lam, inc = start_load, max(1.0 - start_load, 0.0) / steps
    linear = _LinearSolver(backend)
    done_steps = 0
    while lam < 1.0 - 1e-12 or done_steps == 0:  # at least one increment: from a state at full load, its solve
        target = min(1.0, lam + inc) if inc > 0 else 1.0
        ok, u1, q1, its, rel = _increment(pb, u, q, q_start, target, tol, max_iter, max_halvings, rows,
                                          done_steps + 1, log, linear, max_step_m)
        total += its
        if not ok:
            inc *= 0.5
            if inc < min_increment * (1.0 - start_load) or inc == 0:
                raise NotConverged(f"Newton's method did not converge from load factor {lam:.4f} even with an "
                                   f"increment of {2 * inc:.2e} (last relative residual {rel:.2e}); the state may "
                                   f"be unstable (a tissue law far outside its range) or the contact too stiff")
            if log:
                log(f"  cut back: load increment halved to {inc:.4f}")
            continue
        u, q, lam = u1, q1, target
        done_steps += 1
        if adapt and its <= 6:
            inc *= 2.0
        r_u, _, _, _, F = _residual(pb, u, q, lam, False)
        R = np.zeros(n)
        R[pb.fixed_dofs] = r_u[pb.fixed_dofs]
        curve.append({"load_factor": lam, "reaction_N": R.reshape(-1, 3).sum(axis=0), "reactions": R[pb.fixed_dofs],
                      "contact_force_N": float(F.sum()) if F is not None else 0.0})
    r_u, r_q, _, _, F = _residual(pb, u, q, 1.0, False)
    rel = _relative(pb, r_u, r_q, 1.0)
    return NewtonResult(u, q, F if F is not None else np.zeros(0), r_u[pb.fixed_dofs], total, rel, rows,
                        done_steps, time.perf_counter() - t0, curve, linear.factorisations)


def _relative(pb: StaticProblem, r_u: np.ndarray, r_q: np.ndarray, lam: float) -> float:
    """‖r‖ over the load's scale: the external force, the push, the reactions at the prescribed DOFs."""
    res = np.sqrt(np.sum(r_u[pb.free] ** 2) + np.sum(r_q ** 2))
    scale = np.linalg.norm(lam * pb.f_ext) + np.linalg.norm(r_u[pb.fixed_dofs])
    if pb.n_g:
        scale += lam * abs(pb.ground.force_N)
    return float(res / max(scale, 1e-30))


def _increment(pb, u, q, q_start, lam, tol, max_iter, max_halvings, rows, step_no, log, linear, max_step_m):
    """One load increment to ``lam`` by damped Newton; its first iteration carries the prescribed values' change
    through the tangent (a linear predictor). Returns (converged, u, q, iterations, relative residual)."""
    u, q = u.copy(), q.copy()
    unknown, given = _split(pb)
    rel = np.inf
    try:
        r_u, r_q, K, delta, F = _residual(pb, u, q, lam, True)
    except InvertedElement:
        return False, u, q, 0, rel
    change = np.zeros(len(given))  # the prescribed values' change over this increment
    nf = len(pb.fixed_dofs)
    change[:nf] = lam * pb.fixed_values - u[pb.fixed_dofs]
    if pb.contact is not None and pb.n_g == 0:
        change[nf:] = q_start + lam * (pb.ground_q - q_start) - q
    for it in range(1, max_iter + 1):
        if pb.n_g and not (delta >= 0).any():  # a force-driven ground not yet touching: move it to the nearest
            q[0] += -delta.max()
            r_u, r_q, K, delta, F = _residual(pb, u, q, lam, True)
        g = _gradient(pb, r_u, r_q)[unknown]
        rel = _relative(pb, r_u, r_q, lam)
        if rel <= tol and not change.any():
            return True, u, q, it - 1, rel
        # a translating ground's contact solved exactly in the step; a rotating one starts from a settled patch
        # (flatfoot.standing.physiological), where the touching set's step serves and costs far less
        d = _contact_step(pb, K, r_u, delta, F, q, lam, linear) if pb.n_g == 1 and not change.any() else None
        if d is None:
            d, g_model = _newton_step(pb, K, _gradient(pb, r_u, r_q), delta, unknown, given, change, linear)
            if change.any():
                g = g_model  # the prescribed change's work enters the slope
        s, (u1, q1) = _line_search(pb, u, q, lam, unknown, given, d, g, change, rel, max_step_m, max_halvings)
        if s == 0.0:
            return False, u, q, it, rel
        u, q = u1, q1
        change[:] = 0.0
        r_u, r_q, K, delta, F = _residual(pb, u, q, lam, True)
        row = {"load_step": step_no, "load_factor": lam, "iteration": it, "residual_rel": _relative(pb, r_u, r_q, lam),
               "line_search_step": s, "active_contacts": int((delta > 0).sum()) if delta is not None else 0}
        rows.append(row)
        if log:
            log(f"step {step_no} λ={lam:.3f} it {it:2d} |r|/scale={row['residual_rel']:.2e} s={s:.3g}"
                + (f" contacts {row['active_contacts']}" if delta is not None else ""))
    rel = _relative(pb, r_u, r_q, lam)
    return rel <= tol, u, q, max_iter, rel


class _LinearSolver:
    """Newton's linear solves. A fresh sparse Cholesky factorisation costs seconds on the foot; the tangent changes
    little from one iteration to the next, so the last factorisation preconditions conjugate gradients on the new
    tangent, and only when that takes more than ``max_cg`` iterations is the tangent factorised again. Far from
    equilibrium the tangent can be indefinite (compressed tissue that has not yet spread sideways): then its
    diagonal is raised by 0.1 %, 1 %, … of itself until it factorises (a damped Newton step, still downhill)."""

    def __init__(self, backend: str | None, max_cg: int = 25, rtol: float = 1e-10):
        self.backend, self.max_cg, self.rtol = backend, max_cg, rtol
        self.factor = None
        self.factorisations = 0
        self.body_alone_stable = True  #: K_T without contact factorises (:func:`_contact_step`)

    def factor_of(self, A: sp.csr_matrix) -> solvers.Factor:
        """A fresh factorisation of A (with the diagonal shift below if A is indefinite), kept as the preconditioner."""
        diagonal = sp.diags(A.diagonal())
        for shift in (0.0, 1e-3, 1e-2, 1e-1, 1.0):
            self.factorisations += 1
            try:
                self.factor = solvers.factorize(A + shift * diagonal if shift else A, self.backend)
                return self.factor
            except Exception:  # noqa: BLE001 - pardiso's zero-pivot error has no importable base class of its own
                continue
        raise NotConverged("the tangent stays indefinite with its diagonal doubled: the state is unstable")

    def solve(self, A: sp.csr_matrix, g: np.ndarray) -> np.ndarray:
        if self.factor is not None and self.factor.n == A.shape[0]:
            M = spla.LinearOperator(A.shape, matvec=self.factor.solve, dtype=float)
            x, info = spla.cg(A, g, rtol=self.rtol, maxiter=self.max_cg, M=M)
            if info == 0 and np.linalg.norm(A @ x - g) <= 1e-8 * np.linalg.norm(g):
                return x
        return self.factor_of(A).solve(g)


def _line_search(pb, u, q, lam, unknown, given, d, g, change, rel, max_step_m, max_halvings):
    """The step length along ``d`` (module docstring) and the state there; 0 if none lowers the energy.

    The step is first capped so that no node moves more than ``max_step_m`` (far from equilibrium, from a soft
    state, Newton's full step is many times too long); then a full step is taken if it satisfies Armijo's condition
    on the energy, or — where the energy's change is down to round-off, near convergence — lowers the residual;
    otherwise the step shrinks to the minimum of the quadratic through the energy and its slope (at least by 10×,
    at most by 2×)."""
    E0 = _energy(pb, u, q, lam)
    slope = float(g @ d)
    n = pb.body.n_dof
    du = np.zeros(n + (pb.ground.n_dof if pb.contact is not None else 0))
    du[unknown] = d
    longest = float(np.abs(du[:n]).reshape(-1, 3).max()) if n else 0.0
    s = min(1.0, max_step_m / longest) if longest > 0 else 1.0
    for _ in range(max_halvings + 1):
        u1, q1 = _moved(pb, u, q, unknown, given, s * d, change)
        E1 = _energy(pb, u1, q1, lam)
        if np.isfinite(E1):
            if change.any() or E1 <= E0 + 1e-4 * s * slope:
                return s, (u1, q1)
            if rel < 1e-4:  # near convergence the energy's change is round-off: judge by the residual
                r1_u, r1_q, _, _, _ = _residual(pb, u1, q1, lam, False)
                if np.linalg.norm(_gradient(pb, r1_u, r1_q)[unknown]) < np.linalg.norm(g):
                    return s, (u1, q1)
            curvature = E1 - E0 - s * slope
            s = s * float(np.clip(-0.5 * s * slope / curvature if curvature > 0 else 0.5, 0.1, 0.5))
        else:
            s *= 0.25  # an element turned inside out
    return 0.0, (u, q)


def _moved(pb, u, q, unknown, given, d, change):
    """u, q after the step ``d`` on the unknowns and the prescribed ``change`` (in full)."""
    x = np.r_[u, q]
    x[unknown] += d
    x[given] += change
    n = pb.body.n_dof
    return x[:n], x[n:]
