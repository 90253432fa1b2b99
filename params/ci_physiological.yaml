# The physiological profile at CI size: the ci_converged profile's surfaces, mesh and contact choices (so its
# chapters 1–3 are shared with it) and the physiological profile's hyperelastic soft tissue and load. The smoke test
# of chapters 5's and 6's physiological sections.
profile: ci_physiological
base: [ci_converged, physiological]
mesh:
  plantar_edge_mm: 9.0
book:
  converged_profile: ""
  physiological_profile: ""
  sole_convergence_levels: [[12.0, 0.0], [9.0, 0.0]]
  penalty_levels_Pa_per_m: [1.0e+10, 1.0e+11]
