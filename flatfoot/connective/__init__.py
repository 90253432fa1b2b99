"""Ligaments, tendons and the plantar fascia as closed 3-D volumes on the bone surfaces (paper §II.B).

Each structure is a closed surface whose end faces are whole faces of its bones (``attachments.Patch``), so it
shares those nodes with the bones in the volume mesh, and whose other faces run through soft tissue:

* a **strap** (dorsal, plantar, medial, lateral, anterior or posterior ligaments; fascia bands): a sheet made of the
  two patches and a bridge between them, lifted clear of every bone and earlier structure along the side
  direction ``n``, thickened by the ligament's thickness (``lofts.prism``);
* a **plug** (interosseous ligaments): the two facing patches joined across the joint gap (``lofts.zipper_loops``);
* a **tube** (tendons): from the insertion patch along a path found through the soft tissue past the pulley
  landmarks up to just below the shank cut (``routing.route``).

Structures are built in the order ligaments → tendons → fascia, each one becoming an obstacle for the next, and
every one is checked afterwards (closed, no bone crossed, no structure crossed, inside the skin) with the exact
triangle–triangle test of :mod:`flatfoot.geometry.intersect`.

Modules: :mod:`.anatomy` (the tables), :mod:`.attachments` (patches on the bones), :mod:`.routing` (tendon paths),
:mod:`.shapes` (strap, plug, tube), :mod:`.placement` (the search), :mod:`.rip_up`, :mod:`.checks`, :mod:`.build`
(the whole placement), :mod:`.storage` (files between chapters) and :mod:`.figures` (chapter 2's pictures).
"""

from flatfoot.connective.build import build, placement_order
from flatfoot.connective.checks import check, table
from flatfoot.connective.shapes import plug, strap, tube
from flatfoot.connective.storage import load_saved, save
from flatfoot.connective.structures import (
    ConnectiveError,
    ConnectiveParams,
    ConnectiveTissue,
    Structure,
)
from flatfoot.patient.anatomy import foot_length, foot_scale

__all__ = ["ConnectiveError", "ConnectiveParams", "ConnectiveTissue", "Structure", "build", "check", "foot_length",
           "foot_scale", "load_saved", "placement_order", "plug", "save", "strap", "table", "tube"]
