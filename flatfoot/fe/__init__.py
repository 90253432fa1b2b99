"""Stage 5 — the FE model (paper §III): materials (:mod:`.materials`), J_lambda, J_mu, K_ela, K_vis and M
(:mod:`.assembly`), CSM constraints (:mod:`.constraints`), ground contact (:mod:`.contact`), tendon loads
(:mod:`.loads`), sparse solvers (:mod:`.solvers`), the integrator of eq. 3 (:mod:`.integrate`) and the verification
problems (:mod:`.verification`, :mod:`.reference_meshes`)."""
