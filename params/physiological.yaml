# The converged profile's discretisation with large-deformation, hyperelastic plantar soft tissue (issue 33): the
# soft tissue follows a first-order Ogden law fitted in vivo (Petre et al. 2013) in total-Lagrangian kinematics, the
# bones, ligaments, tendons and fascia keep Table I's linear laws, and the standing is the static equilibrium by
# load stepping. Keys left out keep the converged (and so the paper) profile's values.
profile: physiological
base: [converged]
standing:
  soft_tissue_law: petre2013_ogden       # data/hyperelastic_laws.csv: μ = 13.3 kPa, α = 17.7, k = 2.65 MPa
  load_steps: 10                         # the first load increment a tenth of the push; each converged one doubles
  body_weight_share: 0.5                 # quiet bipedal standing: half the body weight on each foot (Cheung 2005,
                                         # and the pressure-plate bands chapter 6 compares with are bipedal)
book:
  converged_profile: ""
  physiological_profile: ""
