"""The canonical bone names: the one list every patient folder and every later step uses.

Names follow the right-foot BodyParts3D files. The foot has 26 bones (7 tarsals, 5 metatarsals,
14 phalanges) plus the distal tibia and fibula, which carry the fixed boundary. Middle and distal
phalanges are optional because many segmentations fuse them with the proximal phalanx; the hallux
has no middle phalanx.
"""

from __future__ import annotations

import csv
from pathlib import Path

from flatfoot.io import paths

TARSALS = (
    "talus",
    "calcaneus",
    "navicular",
    "cuboid",
    "medial_cuneiform",
    "intermediate_cuneiform",
    "lateral_cuneiform",
)
METATARSALS = tuple(f"metatarsal_{k}" for k in range(1, 6))
PROXIMAL_PHALANGES = tuple(f"proximal_phalanx_{k}" for k in range(1, 6))
MIDDLE_PHALANGES = tuple(f"middle_phalanx_{k}" for k in range(2, 6))
DISTAL_PHALANGES = tuple(f"distal_phalanx_{k}" for k in range(1, 6))
SHANK = ("tibia", "fibula")

#: Every canonical bone name, proximal to distal.
CANONICAL_BONES = SHANK + TARSALS + METATARSALS + PROXIMAL_PHALANGES + MIDDLE_PHALANGES + DISTAL_PHALANGES
#: Bones a patient folder must provide.
REQUIRED_BONES = SHANK + TARSALS + METATARSALS + PROXIMAL_PHALANGES
#: Bones a patient folder may leave out (fused into the proximal phalanx by the segmentation).
OPTIONAL_BONES = MIDDLE_PHALANGES + DISTAL_PHALANGES
#: Bones of the foot proper (everything but the shank).
FOOT_BONES = TARSALS + METATARSALS + PROXIMAL_PHALANGES + MIDDLE_PHALANGES + DISTAL_PHALANGES


def ray(bone: str) -> int | None:
    """The ray (1 = hallux … 5 = little toe) a metatarsal or phalanx belongs to, else None."""
    head, _, tail = bone.rpartition("_")
    if head in ("metatarsal", "proximal_phalanx", "middle_phalanx", "distal_phalanx") and tail.isdigit():
        return int(tail)
    return None


def segment_table(path: Path | None = None) -> dict[str, tuple[str, str]]:
    """Bone name → (segment, group), e.g. ``distal_phalanx_1 → ("toe_1", "toe")``."""
    path = Path(path or paths.DATA / "segments.csv")
    with open(path, newline="") as fh:
        return {r["bone"]: (r["segment"], r["group"]) for r in csv.DictReader(fh)}


def separate_phalanges(table: dict[str, tuple[str, str]]) -> dict[str, tuple[str, str]]:
    """The same grouping with every bone its own segment (the 'keep phalanges separate' option)."""
    return {bone: (bone, group) for bone, (_, group) in table.items()}
