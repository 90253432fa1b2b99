# Paper-size run: the model of Wang et al. (EMBC 2014) at its published resolution.
profile: paper
neighbour_margin_mm: 10.0   # bones farther apart than this are not reported as neighbours
# 04_fe_formulation: foot-like timing mesh (phantom skin remeshed to this edge, TetGen max volume) ~66k tets
fe_mesh_edge_mm: 5.0
fe_mesh_max_volume_mm3: 35.0
cantilever_levels: [1, 2, 4, 8]
# 01_surface_meshes: joint space, soft tissue under the skin, and the surface-node budget for the paper's mesh size
min_gap_mm: 1.0
min_skin_clearance_mm: 1.0
surface_node_budget: 4900   # + 750 for nodes_per_attachment, with q 3.8 below: within 15 % of 13,830 nodes, 66,051 tets
skin_node_weight: 0.24      # skin node density relative to the bones' (smooth: fewer nodes; 0.24 keeps its ~1,060)
nodes_per_attachment: 25   # least nodes of a bone per attached structure end, on top of the budget (0: by area)
keep_phalanges_separate: false
carve_spacing_mm: 0.25     # grid of the joint-gap carving (finer: closer to the exact offset bisector, slower)
# 03_volume_mesh: TetGen bounds (radius-edge, dihedral), largest tets per material (0: none), contact candidates,
# and the largest tets of the finer levels for the convergence study (about 3x and 10x the paper's tets)
volume_radius_edge: 3.8     # nodes, tets within ±15 % of the paper at 53 ligaments (3.6: tets +15.2 %; at 50 ligaments 3.2)
volume_min_dihedral_deg: 0.0   # no dihedral bound: with Y the thin tets lie on input faces, which TetGen may not split
volume_soft_tissue_max_volume_mm3: 0.0
volume_bone_max_volume_mm3: 0.0
plantar_max_height_mm: 25.0
convergence_max_volume_mm3: [4.0, 0.9]   # 03 builds and 06 solves the refinements of this profile's mesh (max tet volume)
# 05_balanced_standing: implicit step, end time (the paper: 0.1 s), load ramp (our choice), and a check run at a ten
# times smaller step
dt_s: 0.002
t_end_s: 0.1
ramp_s: 0.05
step_check: true
# 07_surgical_planning: the variants of data/surgical_variants.csv (with the sham control), each through chapters 1–3
# and standing, two at once
surgery_variants: ["none", "sham", "mco_4", "mco_8", "mco_12", "lcl_6", "lcl_8", "lcl_10"]
sweep_workers: 2
