"""flatfoot: a reproducible finite-element model of the flatfoot (Wang et al., IEEE EMBC 2014).

The pipeline runs one way, one module per step: patient surfaces (:mod:`flatfoot.patient`) →
repaired surfaces → connective-tissue volumes → tetrahedral mesh → K_ela, K_vis, M
(:mod:`flatfoot.assembly`) → CSM integration with ground contact (:mod:`flatfoot.integrate`) →
plantar pressure.
"""

__version__ = "0.1.0"
