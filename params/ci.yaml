# Coarse, short run for CI smoke tests: the same steps, smaller meshes and shorter studies. Keys left out keep the
# paper profile's values (the dataclass defaults).
profile: ci
surface:
  surface_node_budget: 3000
  skin_node_weight: 0.2
  nodes_per_attachment: 0                # by area alone
  carve_spacing_mm: 0.5                  # paper: 0.25; the carving's grid error is then up to about 0.25 mm
connective:
  attempts: 8                            # paper: 24; a failing structure tries them all
mesh:
  radius_edge: 2.0
  min_dihedral_deg: 10.0
surgery:
  noise_runs: 2                          # paper: 5; the smoke test's band from two
book:
  fe_mesh_edge_mm: 9.0
  fe_mesh_max_volume_mm3: 300.0
  cantilever_levels: [1, 2, 4]
  hertz_levels: [0]                      # the coarsest Hertz mesh (the suite solves all three in tests/fe)
  convergence_max_volume_mm3: [60.0, 20.0]
  step_check: false
  sensitivity_factors: ["p_coef (eq. 4)", "mass matrix", "time step"]   # a smoke test of the study
  surgery_variants: [none, sham, lcl_8]  # the sweep's smoke test (the sham: the identity)
  workers: 2                             # 06, 07 on a local Dask cluster (the suite compares it with a serial run)
  sweep_profile: ""                      # the sweep on this profile (the suite's time)
  converged_profile: ci_converged        # 05, 06: the converged choices at this size
  physiological_profile: ""              # 05, 06: none beside it: ci_physiological takes 8 min on the phantom
                                         # (the suite's budget); the tests solve hyperelastic standing on a block
  physiological_laws: []                 # 06: no law study at this size (the suite runs the laws in tests/)
