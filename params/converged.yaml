# The paper's model (Table I's linear materials, the same loads and the same 0.1 s) with its discretisation made to
# converge (issue 32): a resolved sole, locking-free soft tissue, area-consistent contact stiff enough to be rigid,
# and a ground that finds the sole by force and moment balance. Keys left out keep the paper profile's values.
profile: converged
mesh:
  plantar_edge_mm: 3.0                   # the sole's faces split until no edge exceeds 4 mm (median 2 mm)
standing:
  penalty: area                          # pressure = k_p · penetration, force = pressure × tributary area
  area_penalty_Pa_per_m: 1.0e+11         # 100 kPa at 1 µm: rigid (chapter 6's penalty study)
  ground_start: skin_sole                # start on the plane the skin's sole rests on under the shank's axis
  ground_rotates: true                   # and rotate until the contact force's centre is under it
  soft_tissue_element: nodal_pressure_tet4   # the average-nodal-pressure tet: no volumetric locking at ν = 0.49
book:
  converged_profile: ""                   # this is the converged one
  physiological_profile: ""              # and shows no other beside it
  sole_convergence_levels: [[6.0, 0.0], [3.0, 0.0], [2.25, 0.0]]   # 06: the sole and the volume refined
  penalty_levels_Pa_per_m: [1.0e+9, 1.0e+10, 1.0e+11, 1.0e+12]     # 06: toward the rigid limit
