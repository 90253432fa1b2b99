"""Stage 7 — validation (issue 7): figures beside the paper's and the literature's, the sensitivity and
convergence studies (:mod:`.study`), measured pressure (:mod:`.measured_pressure`) and the figures (:mod:`.figures`)."""

from flatfoot.validation.study import (
    METRICS,
    Factor,
    StudyError,
    compare,
    convergence_rate,
    load_factors,
    load_targets,
    one_at_a_time,
    relative_change,
    run_all,
    settle_time,
)

__all__ = ["Factor", "METRICS", "StudyError", "compare", "convergence_rate", "load_factors", "load_targets",
           "one_at_a_time", "relative_change", "run_all", "settle_time"]
