# Coarse, short run for CI smoke tests: same steps, smaller meshes and shorter simulations.
profile: ci
neighbour_margin_mm: 10.0
