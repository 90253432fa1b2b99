"""Hyperelastic laws for the large-deformation soft tissue: first-order Ogden and neo-Hooke, as data.

The strain energy per reference volume splits into an isochoric and a volumetric part,

    W(C) = W_iso(C̄) + U(J),      C = FᵀF,  J = det F,  C̄ = J^{-2/3} C,

    Ogden (first order):  W_iso = (2μ/α²) (λ̄₁^α + λ̄₂^α + λ̄₃^α − 3) = (2μ/α²) (J^{-α/3} tr C^{α/2} − 3)
    neo-Hooke:            the Ogden law with α = 2, W_iso = (μ/2) (Ī₁ − 3)

with μ the small-strain shear modulus, and U(J) = κ/2 (J − 1)² ("quadratic") or κ/2 (ln J)² ("log", FEBio's
uncoupled form). The second Piola–Kirchhoff stress S = 2 ∂W/∂C and the material tangent ℂ = 4 ∂²W/∂C∂C are

    S_iso = (2μ/α) J^{-α/3} [C^{α/2−1} − ⅓ tr(C^{α/2}) C⁻¹]
    ℂ_iso = −(2μ/3) J^{-α/3} [(C^{α/2−1} − ⅓ tr(C^{α/2}) C⁻¹) ⊗ C⁻¹ + C⁻¹ ⊗ C^{α/2−1}]
            + (4μ/α) J^{-α/3} [∂C^{α/2−1}/∂C + ⅓ tr(C^{α/2}) C⁻¹ ⊙ C⁻¹]
    S_vol = J p C⁻¹,   ℂ_vol = J (p + J p̃) C⁻¹ ⊗ C⁻¹ − 2 J p C⁻¹ ⊙ C⁻¹,   p = U'(J), p̃ = U''(J)

where (A ⊙ B)_IJKL = ½ (A_IK B_JL + A_IL B_JK). The matrix power's derivative is the Daleckii–Krein formula in
C's eigenbasis, with the divided differences of x^q evaluated as y^{q−1} expm1(q ln r) / expm1(ln r), r = x/y, which
stays exact as two eigenvalues meet (the stress and tangent are smooth there). Everything is vectorised over points:
C (n, 3, 3) → S (n, 3, 3), ℂ (n, 3, 3, 3, 3). SI units: moduli in Pa. The laws' values are in
``data/hyperelastic_laws.csv`` with their sources.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flatfoot.io import paths

MODELS = ("ogden", "neo_hooke")
VOLUMETRIC = ("quadratic", "log")


@dataclass(frozen=True)
class HyperelasticLaw:
    name: str
    model: str  #: "ogden" or "neo_hooke"
    mu_Pa: float  #: small-strain shear modulus μ
    alpha: float  #: Ogden exponent (2 for neo-Hooke)
    bulk_Pa: float  #: κ of U(J)
    volumetric: str = "quadratic"  #: U(J): "quadratic" κ/2 (J − 1)², "log" κ/2 (ln J)²
    source: str = ""

    def __post_init__(self):
        if self.model not in MODELS or self.volumetric not in VOLUMETRIC:
            raise ValueError(f"hyperelastic law '{self.name}': model must be one of {MODELS} and volumetric one of "
                             f"{VOLUMETRIC}; got {self.model!r}, {self.volumetric!r}")
        if self.mu_Pa <= 0 or self.bulk_Pa <= 0 or self.alpha == 0:
            raise ValueError(f"hyperelastic law '{self.name}': μ and κ must be positive and α non-zero")
        if self.model == "neo_hooke" and self.alpha != 2:
            raise ValueError(f"hyperelastic law '{self.name}': a neo-Hooke law has α = 2, got {self.alpha}")

    @property
    def poisson_ratio(self) -> float:
        """The small-strain ν = (3κ − 2μ) / (2 (3κ + μ))."""
        return (3 * self.bulk_Pa - 2 * self.mu_Pa) / (2 * (3 * self.bulk_Pa + self.mu_Pa))

    def U(self, J: np.ndarray) -> np.ndarray:
        """Volumetric energy U(J) (Pa)."""
        return 0.5 * self.bulk_Pa * ((J - 1.0) ** 2 if self.volumetric == "quadratic" else np.log(J) ** 2)

    def dU(self, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(U'(J), U''(J)) (Pa): the pressure-like p and its derivative p̃."""
        k = self.bulk_Pa
        if self.volumetric == "quadratic":
            return k * (J - 1.0), np.full_like(J, k)
        lnJ = np.log(J)
        return k * lnJ / J, k * (1.0 - lnJ) / J ** 2


def load_laws(path: str | Path | None = None) -> dict[str, HyperelasticLaw]:
    """The table of laws by name; ``path`` defaults to ``data/hyperelastic_laws.csv`` (moduli in kPa there)."""
    path = Path(path or paths.DATA / "hyperelastic_laws.csv")
    out = {}
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            try:
                out[row["law"]] = HyperelasticLaw(row["law"], row["model"], float(row["mu_kPa"]) * 1e3,
                                                  float(row["alpha"]), float(row["bulk_kPa"]) * 1e3,
                                                  row["volumetric"], row["source"])
            except ValueError as err:
                raise ValueError(f"{path}: {err}") from err
    return out


def _add_outer(out: np.ndarray, A: np.ndarray, B: np.ndarray, w: np.ndarray, scratch: np.ndarray) -> None:
    """out += w (A ⊗ B), (A ⊗ B)_IJKL = A_IJ B_KL, with ``out`` and ``scratch`` (n, 9, 9) and w (n,)."""
    n = len(A)
    np.multiply((A.reshape(n, 9) * w[:, None])[:, :, None], B.reshape(n, 1, 9), out=scratch)
    out += scratch


def _spectral(Q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Σ_a w_a Q_a ⊗ Q_a (n, 3, 3) from the eigenvectors Q (n, 3, 3: columns) and the weights w (n, 3)."""
    return (Q * w[:, None, :]) @ Q.transpose(0, 2, 1)


def _divided_differences(c: np.ndarray, q: float) -> np.ndarray:
    """D_ab = (c_a^q − c_b^q) / (c_a − c_b), and q c_a^{q−1} where they meet: (n, 3, 3)."""
    x, y = c[:, :, None], c[:, None, :]
    L = np.log(x / y)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(L == 0.0, q, np.expm1(q * L) / np.where(L == 0.0, 1.0, np.expm1(L)))
    return y ** (q - 1.0) * ratio


def stress_tangent(C: np.ndarray, J: np.ndarray, law: HyperelasticLaw, pressure: np.ndarray | None = None,
                   tangent: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """S and ℂ of the module docstring at ``n`` points.

    Parameters
    ----------
    C : (n, 3, 3) right Cauchy–Green tensors
    J : (n,) det F (> 0)
    law : the hyperelastic law
    pressure : (n,) or None
        None: the volumetric part of U(J) itself. Given: S_vol = J p C⁻¹ with this p (Pa) and p̃ = 0 in ℂ_vol
        (the element's share of a nodal volumetric energy, :mod:`flatfoot.fe.large_strain`).
    tangent : False to skip ℂ.

    Returns
    -------
    S : (n, 3, 3) Pa;  ℂ : (n, 3, 3, 3, 3) Pa, or None.
    """
    mu, a = law.mu_Pa, law.alpha
    c, Q = np.linalg.eigh(C)
    g = J ** (-a / 3.0)
    T = np.sum(c ** (a / 2.0), axis=1)
    Ci = _spectral(Q, 1.0 / c)
    A1 = _spectral(Q, c ** (a / 2.0 - 1.0))
    dev = A1 - (T / 3.0)[:, None, None] * Ci
    if pressure is None:
        p, pt = law.dU(J)
    else:
        p, pt = pressure, np.zeros_like(J)
    S = (2.0 * mu / a) * g[:, None, None] * dev + (J * p)[:, None, None] * Ci
    if not tangent:
        return S, None
    D = _divided_differences(c, a / 2.0 - 1.0)
    n = len(C)
    M = (Q[:, :, None, :, None] * Q[:, None, :, None, :]).reshape(n, 9, 9)  # Q_ia Q_jb: rows (i, j), cols (a, b)
    CC = ((M * D.reshape(n, 1, 9)) @ M.transpose(0, 2, 1)).reshape(n, 3, 3, 3, 3)  # ½ of dA1 before symmetrising
    CC += CC.transpose(0, 1, 2, 4, 3)
    CC *= ((2.0 * mu / a) * g)[:, None, None, None, None]  # (4μ/α) g ∂C^{α/2−1}/∂C
    flat, scratch = CC.reshape(n, 9, 9), M  # M is not needed any more: the scratch of the outer products
    w = -(2.0 * mu / 3.0) * g
    _add_outer(flat, dev, Ci, w, scratch)
    _add_outer(flat, Ci, A1, w, scratch)
    _add_outer(flat, Ci, Ci, J * (p + J * pt), scratch)
    w = (4.0 * mu / a) * g * T / 3.0 - 2.0 * J * p  # the ⊙ term: ½ w (Ci_IK Ci_JL + Ci_IL Ci_JK)
    half = scratch.reshape(n, 3, 3, 3, 3)
    np.multiply((0.5 * w[:, None, None] * Ci)[:, :, None, :, None], Ci[:, None, :, None, :], out=half)
    CC += half
    CC += half.transpose(0, 1, 2, 4, 3)
    return S, CC


def energy_density(C: np.ndarray, J: np.ndarray, law: HyperelasticLaw, volumetric: bool = True) -> np.ndarray:
    """W per reference volume at ``n`` points (Pa = J/m³); ``volumetric`` False: W_iso alone."""
    a = law.alpha
    c = np.linalg.eigvalsh(C)
    W = (2.0 * law.mu_Pa / a ** 2) * (J ** (-a / 3.0) * np.sum(c ** (a / 2.0), axis=1) - 3.0)
    return W + law.U(J) if volumetric else W
