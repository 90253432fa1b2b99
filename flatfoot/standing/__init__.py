"""Stage 6 — balanced standing on the foot mesh (paper §IV): the model and its run (:mod:`.model`), plantar pressure
as clinicians read it (:mod:`.pressure`) and the figures (:mod:`.figures`)."""

from flatfoot.standing.model import (
    StandingModel,
    StandingParams,
    build,
    checks,
    element_stress,
    ground_height_mm,
    key_figures,
    plantar_result,
    stiffness_groups,
)
from flatfoot.standing.runner import run

__all__ = ["StandingModel", "StandingParams", "build", "checks", "element_stress", "ground_height_mm", "key_figures",
           "plantar_result", "run", "stiffness_groups"]
