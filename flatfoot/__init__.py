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
import os
import sys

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


#: With this variable naming a folder, the process appends every file it opens under the project's ``data/`` to
#: ``<folder>/<pid>.txt``, once each: how the suite finds which tables a chapter reads (its kernel and its Dask
#: workers inherit the variable), to compare with the Makefile's ``TABLES_<chapter>``.
RECORD_READS_ENV = "FLATFOOT_RECORD_READS"


def _record_reads(folder: str) -> None:
    data = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data") + os.sep
    record = os.path.join(folder, f"{os.getpid()}.txt")
    seen, busy = set(), [False]

    def hook(event: str, args: tuple) -> None:
        if event != "open" or busy[0] or isinstance(args[0], int):
            return
        path = os.path.abspath(os.fsdecode(args[0]))
        if not path.startswith(data) or path in seen:
            return
        seen.add(path)
        busy[0] = True
        try:
            os.makedirs(folder, exist_ok=True)
            with open(record, "a") as fh:
                fh.write(path[len(data):] + "\n")
        finally:
            busy[0] = False

    sys.addaudithook(hook)


if os.environ.get(RECORD_READS_ENV):
    _record_reads(os.environ[RECORD_READS_ENV])

