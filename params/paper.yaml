# Paper-size run: the model of Wang et al. (EMBC 2014) at its published resolution. Every value set here is also
# the default of its dataclass (a test asserts it), so a run by hand without a profile computes this one.
profile: paper
surface:                                 # chapter 1 (flatfoot.surfaces.SurfaceParams)
  min_gap_mm: 1.0                        # joint space left between neighbouring bone segments
  min_skin_clearance_mm: 1.0             # least soft tissue between any bone and the skin
  surface_node_budget: 4900              # + 750 for nodes_per_attachment, with radius_edge 3.8 below: within 15 % of
                                         # the paper's 13,830 nodes and 66,051 tets
  skin_node_weight: 0.24                 # skin node density relative to the bones' (smooth: fewer nodes; keeps ~1,060)
  nodes_per_attachment: 25               # least nodes of a bone per attached structure end (0: by area alone)
  keep_phalanges_separate: false
  carve_spacing_mm: 0.25                 # grid of the joint-gap carving (finer: closer to the exact bisector, slower)
  soft_checks: []                        # every hard check of chapter 1 stops the build (none downgraded)
connective:                              # chapter 2 (flatfoot.connective.ConnectiveParams)
  attempts: 24                           # placements tried per structure before giving up
  min_patch_separation_mm: 8.0
  clearance_mm: 0.6
  rip_up_neighbours: 4
mesh:                                    # chapter 3: TetGen (flatfoot.mesh.containers.MeshParams)
  radius_edge: 3.8                       # nodes and tets within ±15 % of the paper's
  min_dihedral_deg: 0.0                  # no bound: with Y the thin tets lie on input faces, which TetGen may not split
  max_dihedral_deg: 150.0
  soft_tissue_max_volume_mm3: 0.0        # largest tets per material (0: no bound)
  bone_max_volume_mm3: 0.0
  plantar_edge_mm: 0.0                   # the sole as chapter 1 left it (about 7 mm between nodes)
node_sets:                               # chapter 3 (flatfoot.mesh.node_sets.NodeSetParams)
  plantar_max_height_mm: 25.0            # contact candidates lie at most this far above the lowest skin node
standing:                                # chapter 5 (flatfoot.standing.StandingParams)
  dt_s: 0.002                            # implicit step
  t_end_s: 0.1                           # the paper's 0.1 s
  ramp_s: 0.05                           # load ramp (our choice: the paper gives none)
  penalty: paper                         # eq. 4: k = p_coef · E per node
  p_coef: 0.1
  ground_start: bone_landmarks           # the ground's normal: chapter 1's plantar frame
  ground_rotates: false                  # it only translates (holds any moment)
  soft_tissue_element: tet4              # linear tetrahedra everywhere
  soft_tissue_law: ""                    # the linear Table I soft tissue, small strain (else a law of
                                         # data/hyperelastic_laws.csv: large deformation, static)
  load_steps: 1                          # the hyperelastic static solve's load increments to the full push
  newton_tol: 1.0e-8                     # and its Newton tolerance (residual over the load's scale)
  articulated: false                     # the joints bonded through the soft tissue in their gaps, as the paper's
  joint_max_gap_mm: 3.0                  # (articulated) articular faces: bone faces this close to the other bone's
  joint_penalty_Pa_per_m: 1.0e+11        # (articulated) the joints' contact pressure per penetration
  omega: 1000.0                          # CSM ω (s⁻¹)
  body_weight_share: 1.0                 # the paper puts the whole body weight on one foot
surgery:                                 # chapter 7's variants (flatfoot.surgery.planning.SweepParams)
  method: morph                          # the unoperated mesh moved by the operation (remesh: chapters 1-3 again)
  morph:                                 # flatfoot.surgery.morph.MorphParams
    blend_mm: 10.0                       # the cut bone's motion blended across the cut over this width
    min_volume_ratio: 0.05               # a tet shrunk below this fraction of its volume refuses the morph
    stiffening: 1.0                      # the extension's tet stiffness ~ volume^-1 (small tets deform least)
    steps: 8                             # the bones' motion in 8 increments
    joint_reach_mm: 5.0                  # bone nodes this close to a bone that moves otherwise follow the extension
  noise_runs: 5                          # shams with tiny perturbations: each figure's noise band
  noise_shift_um: 0.5                    # tuberosity shift within +-0.5 um
  noise_jitter_um: 0.1                   # every free node jittered by 0.1 um (standard deviation per axis)
  noise_seed: 35
  noise_factor: 2.0                      # an effect counts beyond 2 noise bands
book:                                    # the chapters' own studies (flatfoot.config.BookParams)
  neighbour_margin_mm: 10.0
  fe_mesh_edge_mm: 5.0                   # 04: foot-like timing mesh, ~66k tets
  fe_mesh_max_volume_mm3: 35.0
  cantilever_levels: [1, 2, 4, 8]
  hertz_levels: [0, 1, 2]                # 04: the Hertz contact check on three meshes (21k, 35k, 100k tets)
  convergence_max_volume_mm3: [4.0, 0.9] # 03 builds and 06 solves these refinements (about 3x and 10x the tets)
  step_check: true                       # 05: a check run at a ten times smaller step
  sensitivity_factors: []                # 06: empty: every factor of data/sensitivity_factors.csv
  surgery_variants: [none, sham, mco_4, mco_8, mco_12, lcl_6, lcl_8, lcl_10]
  articulated_flatfoot: true             # 07: the healthy and the PTTD foot also stand with the joints open
  workers: 2                             # 06, 07: studies' runs and variants at once (local Dask workers)
  scheduler: ""                          # 06, 07: a Dask scheduler's address instead ("": DASK_SCHEDULER_ADDRESS, else local)
  sweep_profile: converged               # 07: the chapter and its sweep on the converged profile
  converged_profile: converged           # 05, 06: shown beside this profile
  physiological_profile: physiological   # 05, 06: and the hyperelastic one
  physiological_laws: [chokhandre2012_ogden, paper_neo_hooke]   # 06: its soft tissue with the other laws
