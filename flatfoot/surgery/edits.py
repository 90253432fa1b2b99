"""Operations as geometry edits on the patient's bone surfaces (issue 8 §3), before the normal pipeline runs.

**Medializing calcaneal osteotomy (MCO).** The calcaneal tuberosity is cut off by a plane and shifted medially, and
the two fragments are joined again as one bone (the healed state the standing model needs). The plane runs behind
the posterior facet, from postero-superior to antero-inferior: it passes through the point at ``cut_fraction`` of
the calcaneus's length from its posterior end (along the foot frame's ``long``, at the bone's mid-height), and its
normal is ``long`` tilted about the medial axis by ``tilt_deg`` toward ``up``. The shift is along the foot frame's
medial axis, which lies in the cut plane, so the two cut faces stay in contact. The heel's skin moves with the
tuberosity (the heel pad is fixed to it), blended to nothing across the cut plane and above the calcaneus.

The plane's position and tilt are parameters (``MCOParams``), not anatomy tables: the defaults are our choice of a
typical oblique cut (no source gives one number).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from flatfoot.interfaces import manifold
from flatfoot.patient.frame import FootAxes
from flatfoot.surgery.arch import bone_axis


@dataclass(frozen=True)
class MCOParams:
    shift_mm: float = 8.0  #: medial displacement of the tuberosity fragment
    cut_fraction: float = 0.4  #: where the cut plane meets the bone's long axis, from its posterior end
    tilt_deg: float = 45.0  #: the plane's normal: ``long`` turned toward ``up`` by this angle
    skin_blend_mm: float = 20.0  #: the heel's skin follows the shift fully this far from the plane and the bone's top


def mco_plane(calcaneus: trimesh.Trimesh, axes: FootAxes, p: MCOParams) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit normal) of the MCO cut; the normal points toward the anterior fragment."""
    x = axes.local(calcaneus.vertices)
    lo, hi = x.min(axis=0), x.max(axis=0)
    t = np.radians(p.tilt_deg)
    normal = np.cos(t) * axes.long + np.sin(t) * axes.up
    point = axes.to_world([lo[0] + p.cut_fraction * (hi[0] - lo[0]), 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])])
    return point, normal / np.linalg.norm(normal)


def _smoothstep(tau: np.ndarray) -> np.ndarray:
    tau = np.clip(tau, 0.0, 1.0)
    return tau * tau * (3 - 2 * tau)


def mco(bones: dict[str, trimesh.Trimesh], skin: trimesh.Trimesh, axes: FootAxes, params: MCOParams | None = None
        ) -> tuple[dict[str, trimesh.Trimesh], trimesh.Trimesh, dict]:
    """The bones and skin after an MCO: a new calcaneus (anterior fragment joined to the shifted tuberosity), every
    other bone unchanged, and the heel's skin shifted with the tuberosity: by the full shift posterior of the plane
    and below the calcaneus's top, blended (smoothstep) to nothing over ``skin_blend_mm`` across the plane and above
    the top. Returns (bones, skin, report) with the fragments' volumes and the cut plane."""
    p = params or MCOParams()
    if "calcaneus" not in bones:
        raise KeyError("MCO needs a 'calcaneus' bone")
    calc = bones["calcaneus"]
    point, n = mco_plane(calc, axes, p)
    offset = float(point @ n)
    posterior = manifold.keep_below(calc, n, offset)
    anterior = manifold.keep_below(calc, -n, -offset)
    if posterior.volume <= 0 or anterior.volume <= 0:
        raise ValueError(f"the MCO plane at {p.cut_fraction:.2f} of the calcaneus's length does not cut it in two")
    shifted = posterior.copy()
    shifted.apply_translation(p.shift_mm * axes.medial)
    joined = manifold.union([anterior, shifted])
    if not joined.is_watertight or joined.body_count != 1:
        raise ValueError(f"the MCO fragments shifted by {p.shift_mm} mm no longer touch: no single calcaneus")
    out = dict(bones)
    out["calcaneus"] = joined
    sv = np.asarray(skin.vertices, dtype=float)
    top = float(axes.heights(calc.vertices).max())
    w = (_smoothstep(((offset - sv @ n) + p.skin_blend_mm / 2) / p.skin_blend_mm)
         * _smoothstep((top + p.skin_blend_mm - axes.heights(sv)) / p.skin_blend_mm))
    new_skin = trimesh.Trimesh(sv + np.outer(w * p.shift_mm, axes.medial), skin.faces, process=False)
    report = {"shift_mm": p.shift_mm, "cut_point_mm": point, "cut_normal": n,
              "tuberosity_volume_mm3": float(posterior.volume), "anterior_volume_mm3": float(anterior.volume),
              "volume_change_pct": 100 * (joined.volume / calc.volume - 1),
              "moved_skin_vertices": int((w * p.shift_mm > 0).sum())}
    return out, new_skin, report


@dataclass(frozen=True)
class LCLParams:
    graft_mm: float = 8.0  #: opening of the osteotomy at the calcaneus's lateral cortex (the graft's length there)
    cut_from_front_mm: float = 15.0  #: the cut lies this far behind the calcaneus's anterior end (Evans: 1–1.5 cm)
    skin_blend_mm: float = 20.0  #: the skin turns with the forefoot over this length around the cut


#: Bones that stay with the hindfoot in an LCL; every other one turns with the forefoot.
HINDFOOT = ("tibia", "fibula", "talus", "calcaneus")


def _turn(x: np.ndarray, pivot: np.ndarray, up: np.ndarray, angle) -> np.ndarray:
    """Points turned about the axis ``up`` through ``pivot`` by ``angle`` (rad; one per point or one for all),
    turning ``long`` toward ``medial`` = up × long for angle > 0 (Rodrigues' formula)."""
    d = np.asarray(x, float) - pivot
    a = np.asarray(angle, float).reshape(-1, 1)
    u = np.asarray(up, float)
    return pivot + d * np.cos(a) + np.cross(u, d) * np.sin(a) + np.outer(d @ u, u) * (1 - np.cos(a))


def lcl(bones: dict[str, trimesh.Trimesh], skin: trimesh.Trimesh, axes: FootAxes, params: LCLParams | None = None
        ) -> tuple[dict[str, trimesh.Trimesh], trimesh.Trimesh, dict]:
    """The bones and skin after a lateral column lengthening (Evans type).

    The anterior calcaneus is cut off by a plane across the foot (normal ``long``) ``cut_from_front_mm`` behind its
    front, and the forefoot — that fragment and every bone but those of :data:`HINDFOOT` — turns about a vertical
    axis through the talar head (the centre of the talus's distal fifth), toward medial, by the angle that opens the
    cut by ``graft_mm`` at the calcaneus's lateral cortex. The opening is filled with bone (the graft: the hull of
    the cut section swept through the turn) and the calcaneus, graft and fragment are joined as one bone. The skin
    turns with the forefoot, blended to nothing over ``skin_blend_mm`` around the cut. Returns (bones, skin,
    report)."""
    p = params or LCLParams()
    if not set(HINDFOOT) <= set(bones):
        raise KeyError(f"LCL needs the bones {list(HINDFOOT)}")
    calc = bones["calcaneus"]
    s = axes.lengths(calc.vertices)
    s_cut = s.max() - p.cut_from_front_mm
    if s_cut <= s.min():
        raise ValueError(f"the LCL cut {p.cut_from_front_mm} mm behind the calcaneus's front misses the bone")
    offset = float(axes.origin @ axes.long + s_cut)
    posterior = manifold.keep_below(calc, axes.long, offset)
    anterior = manifold.keep_below(calc, -axes.long, -offset)
    section = np.asarray(posterior.vertices)[np.abs(posterior.vertices @ axes.long - offset) < 1e-6]
    head = axes.to_world(bone_axis(axes, bones["talus"])[1])
    lateral = section[np.argmin((section - head) @ axes.medial)]  # the cut's lateral cortex
    arm = float(np.linalg.norm(((lateral - head) - ((lateral - head) @ axes.up) * axes.up)))
    angle = float(2 * np.arcsin(min(p.graft_mm / (2 * arm), 1.0)))  # the chord at the lateral cortex = graft_mm

    def turn(x, a):
        return _turn(x, head, axes.up, a)

    moved = {}
    for name, m in bones.items():
        moved[name] = m if name in HINDFOOT else trimesh.Trimesh(turn(m.vertices, angle), m.faces, process=False)
    sweep = np.vstack([turn(section, a) for a in np.linspace(0.0, angle, 5)])
    graft = manifold.hull(sweep)
    front = trimesh.Trimesh(turn(anterior.vertices, angle), anterior.faces, process=False)
    joined = manifold.union([posterior, graft, front])
    if not joined.is_watertight or joined.body_count != 1:
        raise ValueError("the LCL calcaneus is not one closed bone after joining its fragments and the graft")
    moved["calcaneus"] = joined
    sv = axes.lengths(skin.vertices)
    w = _smoothstep((sv - (s_cut - p.skin_blend_mm / 2)) / p.skin_blend_mm)
    sk = np.array(skin.vertices, dtype=float)
    sk[w > 0] = turn(sk[w > 0], w[w > 0] * angle)  # the hindfoot's skin is left exactly as it was
    report = {"graft_mm": p.graft_mm, "angle_deg": float(np.degrees(angle)), "pivot_mm": head, "arm_mm": arm,
              "graft_volume_mm3": float(joined.volume - calc.volume), "cut_offset_mm": offset}
    return moved, trimesh.Trimesh(sk, skin.faces, process=False), report
