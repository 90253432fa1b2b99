# Coarse, short run for CI smoke tests: same steps, smaller meshes and shorter simulations.
profile: ci
neighbour_margin_mm: 10.0
fe_mesh_edge_mm: 9.0
fe_mesh_max_volume_mm3: 300.0
cantilever_levels: [1, 2, 4]
min_gap_mm: 1.0
min_skin_clearance_mm: 1.0
surface_node_budget: 3000
keep_phalanges_separate: false
