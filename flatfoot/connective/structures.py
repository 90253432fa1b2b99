"""What a placed structure is: its rule parameters, the structure record and the set of them (paper §II.B)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import trimesh

from flatfoot.connective import routing
from flatfoot.connective.attachments import Patch
from flatfoot.patient import anatomy
from flatfoot.patient.frame import FootAxes


class ConnectiveError(ValueError):
    """A structure whose rule cannot be satisfied on this patient; names the structure and the reason."""


@dataclass(frozen=True)
class ConnectiveParams:
    """Rule parameters (mm at the reference foot length; all scaled with the patient's foot length)."""
    clearance_mm: float = 0.6  #: free soft tissue between a structure's free faces and bones or other structures
    skin_clearance_mm: float = 1.0  #: soft tissue kept between a structure and the skin
    row_spacing_mm: float = 3.5  #: spacing of the bridge rows of a strap (about the bone surfaces' edge length)
    fascia_row_spacing_mm: float = 7.0  #: the same for fascia bands, which run under the bones, not along them
    #: (below the skin's edge length, about 9 mm on the default foot); 3.5 mm gave the paper profile's mesh 23 % more
    #: tets than the paper's, outside the volume mesh's ±15 %
    edge_row_mm: float = 2.0  #: the first and last bridge rows lie this far from the patches
    terrain_sample_mm: float = 0.7  #: spacing of the obstacle samples a strap's bridge is raised over
    overhang_mm: float = 5.0  #: obstacle points more than this above a strap's first sheet are overhangs, not ground
    nearest_slack_mm: float = 4.0  #: tolerance on the closest distance within which ``toward`` chooses the pair
    max_plug_gap_mm: float = 8.0  #: interosseous ligaments span at most this joint gap
    min_thickness_fraction: float = 0.5  #: a strap may thin to this fraction of its thickness under thin skin;
    #: a ligament that finds no other clean placement is tried last as a strap of this fraction of its thickness
    attempts: int = 24  #: candidate placements tried per structure before giving up
    repair_passes: int = 4  #: raises of a strap's bridge vertices whose faces still cross something
    repair_step_mm: float = 0.5  #: each such raise
    repair_max_faces: int = 40  #: no raise where more faces than this cross (seen: none of those became clean)
    min_facing_cos: float = anatomy.MIN_FACING_COS  #: patch faces face the side direction this much (normal · n)
    min_patch_separation_mm: float = 8.0  #: a strap's two attachment vertices lie this far apart across n
    band_attempts: int = 8  #: where no strap is clean: round-band placements tried per band radius
    rip_up_neighbours: int = 4  #: last, a missing ligament or fascia band lifts up to this many ligaments near it
    cap_margin_mm: float = 2.0  #: no attachment on bone faces this close to the shank cut (the caps are the skin's)
    tendon: routing.RouteParams = field(default_factory=lambda: routing.RouteParams(max_ring_spacing_mm=12.0))
    band: routing.RouteParams = field(default_factory=lambda: routing.RouteParams(
        voxel_mm=0.75, box_margin_mm=8.0, ring_spacing_mm=3.0, max_ring_spacing_mm=9.0,
        smoothing_passes=4))  #: routing of round bands


@dataclass
class Structure:
    name: str
    kind: str  #: ligament | tendon | fascia
    shape: str  #: strap | plug | rim | band | tube
    bones: tuple[str, ...]
    patches: list[Patch]
    mesh: trimesh.Trimesh
    length_mm: float
    centreline: np.ndarray  #: (k, 3) points from the first attachment to the other end (mm)
    patch_ranges: tuple[tuple[int, int], ...] = ()  #: vertex ranges of ``mesh`` copied from each patch's bone
    end_direction: np.ndarray | None = None  #: tendons: unit pull direction at the proximal end
    end_vertices: np.ndarray | None = None  #: tendons: indices of the proximal end-face vertices in ``mesh``
    crossings: int | None = None  #: straps: free faces crossing something when built (None: not yet tested)
    thickness_fraction: float = 1.0  #: straps placed only when thinned: the fraction of the table's thickness


@dataclass
class ConnectiveTissue:
    structures: dict[str, Structure]
    axes: FootAxes
    scale: float
    table: pd.DataFrame
    summary: dict


