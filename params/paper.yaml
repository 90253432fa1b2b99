# Paper-size run: the model of Wang et al. (EMBC 2014) at its published resolution.
profile: paper
neighbour_margin_mm: 10.0   # bones farther apart than this are not reported as neighbours
