# The converged profile's choices at CI size: the ci profile's surfaces and meshes (so chapters 1–2 are shared with
# it), the converged profile's modelling choices, a sole refined to 9 mm and short studies. The smoke test of
# chapters 5's and 6's converged sections.
profile: ci_converged
base: [ci, converged]
mesh:
  plantar_edge_mm: 9.0
book:
  converged_profile: ""
  physiological_profile: ""
  sole_convergence_levels: [[12.0, 0.0], [9.0, 0.0]]
  penalty_levels_Pa_per_m: [1.0e+10, 1.0e+11]
