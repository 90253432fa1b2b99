"""Material constants (paper Table I, ``data/materials.csv``) converted to the Lamé form the solver uses.

SI units throughout: density kg/m³, moduli Pa, viscous moduli Pa·s. The viscous Lamé constants use
the same conversion as the elastic ones with the viscous modulus c in place of E (literature.md §1.3).
Bone carries no viscosity: the paper models it as linear elastic and gives it no viscous modulus
(a documented choice, kept in the table as c = 0).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, replace
from pathlib import Path

from flatfoot.io import paths


def lame(modulus: float, nu: float) -> tuple[float, float]:
    """Lamé constants (λ, μ) of an isotropic material with modulus ``modulus`` and Poisson's ratio ``nu``."""
    if not -1.0 < nu < 0.5:
        raise ValueError(f"Poisson's ratio {nu} outside (-1, 0.5)")
    return modulus * nu / ((1 + nu) * (1 - 2 * nu)), modulus / (2 * (1 + nu))


@dataclass(frozen=True)
class Material:
    name: str
    density_kg_m3: float
    E_Pa: float  #: Young's modulus
    c_Pa_s: float  #: viscous modulus of the Voigt model (0: purely elastic)
    nu: float
    source: str = ""

    @property
    def lam(self) -> float:
        return lame(self.E_Pa, self.nu)[0]

    @property
    def mu(self) -> float:
        return lame(self.E_Pa, self.nu)[1]

    @property
    def lam_vis(self) -> float:
        return lame(self.c_Pa_s, self.nu)[0]

    @property
    def mu_vis(self) -> float:
        return lame(self.c_Pa_s, self.nu)[1]

    def scaled(self, stiffness: float = 1.0, viscosity: float = 1.0) -> "Material":
        """The same material with E and c multiplied (e.g. an attenuated ligament)."""
        return replace(self, E_Pa=self.E_Pa * stiffness, c_Pa_s=self.c_Pa_s * viscosity)


def load_materials(path: str | Path | None = None) -> dict[str, Material]:
    """The material table by name; ``path`` defaults to ``data/materials.csv``."""
    path = Path(path or paths.DATA / "materials.csv")
    out = {}
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            m = Material(row["material"], float(row["density_kg_m3"]), float(row["youngs_modulus_MPa"]) * 1e6,
                         float(row["viscous_modulus_Pa_s"] or 0.0), float(row["poisson_ratio"]), row["source"])
            if m.density_kg_m3 <= 0 or m.E_Pa <= 0 or m.c_Pa_s < 0:
                raise ValueError(f"{path}: material '{m.name}' has a non-positive density or modulus")
            lame(m.E_Pa, m.nu)
            out[m.name] = m
    return out
