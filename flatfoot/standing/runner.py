"""One standing run of any profile, reduced to its figures: the linear model's (:func:`flatfoot.standing.model.run`)
or, for a profile with a hyperelastic ``soft_tissue_law`` or ``articulated`` joints, its static equilibrium
(:func:`flatfoot.standing.physiological.run`). The studies and the pipeline call this one."""

from __future__ import annotations

import numpy as np

from flatfoot.fe import assembly, integrate
from flatfoot.mesh.volume import VolumeMesh
from flatfoot.standing import model, physiological


def run(mesh: VolumeMesh, tendons: dict[str, dict], body_weight_N: float, axes_long: np.ndarray, up: np.ndarray,
        params: model.StandingParams | None = None, partial: assembly.PartialMatrices | None = None,
        static: bool = False, sensor_pitch_mm: float = 5.0, steppers: integrate.StepperCache | None = None,
        log=None) -> dict:
    """:func:`flatfoot.standing.model.run`'s figures; with a ``soft_tissue_law`` those of the hyperelastic static
    equilibrium (whatever ``static`` says; ``partial`` and ``steppers`` unused), ``log`` receiving its Newton
    progress, one line per iteration."""
    p = params or model.StandingParams()
    if p.soft_tissue_law or p.articulated:
        return physiological.run(mesh, tendons, body_weight_N, axes_long, up, p, sensor_pitch_mm, log=log)[0]
    return model.run(mesh, tendons, body_weight_N, axes_long, up, p, partial, static, sensor_pitch_mm, steppers)
