"""Stage 8 — surgical planning: the operations as edits of the bone surfaces (:mod:`.edits`), arch metrics
(:mod:`.arch`), the variants and the sweep (:mod:`.planning`) and the sweep's figure (:mod:`.figures`)."""

from flatfoot.surgery.edits import (
    HINDFOOT,
    LCLParams,
    MCOParams,
    lcl,
    mco,
    mco_plane,
)

__all__ = ["HINDFOOT", "LCLParams", "MCOParams", "lcl", "mco", "mco_plane"]
