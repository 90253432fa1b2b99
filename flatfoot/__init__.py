"""flatfoot: a reproducible finite-element model of the flatfoot (Wang et al., IEEE EMBC 2014).

The pipeline runs one way, one subpackage per stage, each importing only the ones before it:

* :mod:`flatfoot.patient` — patient folder, canonical bones, anatomy tables, foot frame (chapter 0)
* :mod:`flatfoot.surfaces` — repaired, gapped, simplified closed surfaces (chapter 1, paper §II.A)
* :mod:`flatfoot.connective` — 62 ligaments, 9 tendons, 6 fascia bands as volumes (chapter 2, §II.B)
* :mod:`flatfoot.mesh` — one conforming, region-tagged tetrahedral mesh (chapter 3, §II.C)
* :mod:`flatfoot.fe` — J_lambda, J_mu, K_ela, K_vis, M, CSM and contact, the integrator (chapter 4, §III)
* :mod:`flatfoot.standing` — balanced standing and plantar pressure (chapter 5, §IV)
* :mod:`flatfoot.pipeline` — the stages chained: run or load any stage for a patient
* :mod:`flatfoot.validation` — against the paper and the literature; sensitivity, convergence (chapter 6)
* :mod:`flatfoot.surgery` — operations as bone edits and the surgical sweep (chapter 7)

beside :mod:`flatfoot.io` (files and places), :mod:`flatfoot.geometry` (shared geometry),
:mod:`flatfoot.interfaces` (TetGen, pymeshlab, manifold3d, libigl, each wrapped once) and :mod:`flatfoot.config`
(the profiles: the one place parameter values are set).

The names a user calls most are exported here::

    import flatfoot as ff
    profile = ff.load_profile("ci")
    patient = ff.load_patient("data/patients/bodyparts3d_right_foot")
    prepared = ff.prepare_surfaces(patient, profile.surface)
    mesh = ff.load_stage(patient, "mesh")        # after `flatfoot run PATIENT --until mesh`
"""

import importlib

#: The names exported here → (module, name there). They load on first use (PEP 562), so that importing one module
#: of the package — a spawned carving worker, `python -m flatfoot.execute` for every chapter — does not import
#: every stage: eager, these imports cost 2 s in each such process.
_EXPORTS = {
    "Profile": ("flatfoot.config", "Profile"), "ProfileError": ("flatfoot.config", "ProfileError"),
    "load_profile": ("flatfoot.config", "load_profile"),
    "place_structures": ("flatfoot.connective", "build"), "mesh_foot": ("flatfoot.mesh.volume", "mesh_foot"),
    "Patient": ("flatfoot.patient", "Patient"), "PatientError": ("flatfoot.patient", "PatientError"),
    "load_patient": ("flatfoot.patient", "load_patient"),
    "STAGES": ("flatfoot.pipeline", "STAGES"), "load_stage": ("flatfoot.pipeline", "load_stage"),
    "run": ("flatfoot.pipeline", "run"),
    "StandingParams": ("flatfoot.standing", "StandingParams"), "stand": ("flatfoot.standing", "run"),
    "prepare_surfaces": ("flatfoot.surfaces", "prepare_surfaces"),
}

__version__ = "0.2.0"

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'flatfoot' has no attribute {name!r}")
    module, attr = _EXPORTS[name]
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
