# Coarse, short run for CI smoke tests: same steps, smaller meshes and shorter simulations.
profile: ci
neighbour_margin_mm: 10.0
fe_mesh_edge_mm: 9.0
fe_mesh_max_volume_mm3: 300.0
cantilever_levels: [1, 2, 4]
min_gap_mm: 1.0
min_skin_clearance_mm: 1.0
surface_node_budget: 3000
skin_node_weight: 0.2
nodes_per_attachment: 0    # least nodes of a bone per attached structure end, on top of the budget (0: by area)
keep_phalanges_separate: false
carve_spacing_mm: 0.5      # paper: 0.25; the carving's grid error is then up to about 0.25 mm, closed by the vertex step
attempts: 8                # 02: placements tried per structure (paper: 24); a failing one tries them all
volume_radius_edge: 2.0
volume_min_dihedral_deg: 10.0
volume_soft_tissue_max_volume_mm3: 0.0
volume_bone_max_volume_mm3: 0.0
plantar_max_height_mm: 25.0
convergence_max_volume_mm3: [60.0, 20.0]
dt_s: 0.002
t_end_s: 0.1
ramp_s: 0.05
step_check: false
sensitivity_factors: ["p_coef (eq. 4)", "mass matrix", "time step"]   # a smoke test of the study; paper: all
surgery_variants: ["none", "lcl_8"]   # 07: the sweep's smoke test (paper: all seven)
sweep_workers: 1
