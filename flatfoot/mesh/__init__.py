"""Stage 4 — one conforming, region-tagged tetrahedral mesh of the whole foot (paper §II.C).

:mod:`.containers` (the PLC and the volume mesh), :mod:`.volume` (merging the surfaces, TetGen, refinement levels),
:mod:`.heal` (regions, pockets, flat tets), :mod:`.node_sets` (fixed, plantar and tendon nodes), :mod:`.quality`,
:mod:`.volume_io` (npz, VTU, XDMF) and :mod:`.figures` (Fig. 3).
"""
