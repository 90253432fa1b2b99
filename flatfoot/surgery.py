"""Operations as geometry edits on the patient's bone surfaces (issue 8 §3), before the normal pipeline runs.

**Medializing calcaneal osteotomy (MCO).** The calcaneal tuberosity is cut off by a plane and shifted medially, and
the two fragments are joined again as one bone (the healed state the standing model needs). The plane runs behind
the posterior facet, from postero-superior to antero-inferior: it passes through the point at ``cut_fraction`` of
the calcaneus's length from its posterior end (along the foot frame's ``long``, at the bone's mid-height), and its
normal is ``long`` tilted about the medial axis by ``tilt_deg`` toward ``up``. The shift is along the foot frame's
medial axis, which lies in the cut plane, so the two cut faces stay in contact.

The plane's position and tilt are parameters (``MCOParams``), not anatomy tables: the defaults are our choice of a
typical oblique cut (no source gives one number).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from . import booleans
from .frame import FootAxes


@dataclass(frozen=True)
class MCOParams:
    shift_mm: float = 8.0  #: medial displacement of the tuberosity fragment
    cut_fraction: float = 0.4  #: where the cut plane meets the bone's long axis, from its posterior end
    tilt_deg: float = 45.0  #: the plane's normal: ``long`` turned toward ``up`` by this angle


def mco_plane(calcaneus: trimesh.Trimesh, axes: FootAxes, p: MCOParams) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit normal) of the MCO cut; the normal points toward the anterior fragment."""
    v = np.asarray(calcaneus.vertices)
    s, h = (v - axes.origin) @ axes.long, (v - axes.origin) @ axes.up
    t = np.radians(p.tilt_deg)
    normal = np.cos(t) * axes.long + np.sin(t) * axes.up
    point = axes.origin + (s.min() + p.cut_fraction * np.ptp(s)) * axes.long + 0.5 * (h.min() + h.max()) * axes.up
    m = (v - axes.origin) @ axes.medial
    point = point + 0.5 * (m.min() + m.max()) * axes.medial
    return point, normal / np.linalg.norm(normal)


def mco(bones: dict[str, trimesh.Trimesh], axes: FootAxes, params: MCOParams | None = None
        ) -> tuple[dict[str, trimesh.Trimesh], dict]:
    """The bones after an MCO: a new calcaneus (anterior fragment joined to the shifted tuberosity), every other
    bone unchanged. Returns (bones, report) with the fragments' volumes and the cut plane."""
    p = params or MCOParams()
    if "calcaneus" not in bones:
        raise KeyError("MCO needs a 'calcaneus' bone")
    calc = bones["calcaneus"]
    point, n = mco_plane(calc, axes, p)
    offset = float(point @ n)
    posterior = booleans.keep_below(calc, n, offset)
    anterior = booleans.keep_below(calc, -n, -offset)
    if posterior.volume <= 0 or anterior.volume <= 0:
        raise ValueError(f"the MCO plane at {p.cut_fraction:.2f} of the calcaneus's length does not cut it in two")
    shifted = posterior.copy()
    shifted.apply_translation(p.shift_mm * axes.medial)
    joined = booleans.union([anterior, shifted])
    if not joined.is_watertight or joined.body_count != 1:
        raise ValueError(f"the MCO fragments shifted by {p.shift_mm} mm no longer touch: no single calcaneus")
    out = dict(bones)
    out["calcaneus"] = joined
    report = {"shift_mm": p.shift_mm, "cut_point_mm": point, "cut_normal": n,
              "tuberosity_volume_mm3": float(posterior.volume), "anterior_volume_mm3": float(anterior.volume),
              "volume_change_pct": 100 * (joined.volume / calc.volume - 1)}
    return out, report
