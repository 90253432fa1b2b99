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
surface_node_budget: 9000
keep_phalanges_separate: false
# 03_volume_mesh: TetGen bounds (radius-edge, dihedral), largest tets per material (0: none), contact candidates,
# and the largest tet of the finer level shown for convergence studies (about 10x the paper's size)
volume_radius_edge: 1.6
volume_min_dihedral_deg: 10.0
volume_soft_tissue_max_volume_mm3: 0.0
volume_bone_max_volume_mm3: 0.0
plantar_max_height_mm: 25.0
fine_max_volume_mm3: 1.2
