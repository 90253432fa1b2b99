"""Profiles: the one place where parameter values are set, read into the stages' settings dataclasses.

A profile is a YAML file, ``params/<name>.yaml`` (or any path), with one section per stage; each section's keys are
the fields of that stage's dataclass::

    profile: ci
    surface:            # flatfoot.surfaces.SurfaceParams
      surface_node_budget: 3000
    mesh:               # flatfoot.mesh.containers.MeshParams
      radius_edge: 2.0

A profile may name others under ``base:`` (a name or a list, merged in order before its own sections), so it
states only what it changes. A key a profile leaves out keeps its bases' value or the dataclass default, and **the
defaults are the paper profile's values**
(``params/paper.yaml`` sets each of them explicitly; a test asserts the two agree). An unknown section or key, or a
value of the wrong type, is refused with the file, the key and the known keys.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from flatfoot.connective.structures import ConnectiveParams
from flatfoot.io import paths
from flatfoot.mesh.containers import MeshParams
from flatfoot.mesh.node_sets import NodeSetParams
from flatfoot.pipeline import Settings
from flatfoot.standing.model import StandingParams
from flatfoot.surfaces.prepare import SurfaceParams
from flatfoot.surgery.planning import SweepParams


class ProfileError(ValueError):
    """A profile file that cannot be read into the settings; names the file and the key."""


@dataclass(frozen=True)
class BookParams:
    """Settings of the chapters' own studies (not of the model): figures' sizes, studies' levels, the sweep."""
    neighbour_margin_mm: float = 10.0  #: 00: bones farther apart than this are not reported as neighbours
    fe_mesh_edge_mm: float = 5.0  #: 04: the foot-like timing mesh (phantom skin remeshed to this edge)
    fe_mesh_max_volume_mm3: float = 35.0  #: 04: and TetGen's largest tet (about the paper's 66k tets)
    cantilever_levels: tuple[int, ...] = (1, 2, 4, 8)  #: 04: refinements of the cantilever convergence study
    hertz_levels: tuple[int, ...] = (0, 1, 2)  #: 04: which of flatfoot.fe.hertz.LEVELS the Hertz check solves
    #: 03 builds and 06 solves the refinements of this profile's mesh (largest tet, mm³): about 3× and 10× the tets
    convergence_max_volume_mm3: tuple[float, ...] = (4.0, 0.9)
    strict: bool = False  #: 02: stop at the first structure that cannot be placed
    sensor_pitch_mm: float = 5.0  #: 05, 06: the emulated pressure platform's sensor pitch
    step_check: bool = True  #: 05: run again at a ten times smaller step
    sensitivity_factors: tuple[str, ...] = ()  #: 06: factors of data/sensitivity_factors.csv to run; empty: all
    #: 07: the variants of data/surgical_variants.csv (with the sham control), each through chapters 1–3 and standing
    surgery_variants: tuple[str, ...] = ("none", "sham", "mco_4", "mco_8", "mco_12", "lcl_6", "lcl_8", "lcl_10")
    articulated_flatfoot: bool = True  #: 07: the healthy and the PTTD foot also stand with their joints open
    workers: int = 2  #: 06, 07: runs at once (local Dask worker processes of one thread each; 1: in the kernel)
    #: 06, 07 and cohorts: a running Dask scheduler's address (e.g. tcp://host:8786) to run on instead of a local
    #: cluster; "": DASK_SCHEDULER_ADDRESS if set, else local
    scheduler: str = ""
    #: 07: the profile the sweep (and the whole chapter) runs on, the most physical one with 0.1 s standing; its
    #: chapter 1–2 settings must be this profile's (its mesh is chapter 5's beside this one); "": this profile
    sweep_profile: str = "converged"
    #: 05, 06: the profile shown beside this one (its surfaces and connective tissue shared when their settings are
    #: this profile's); "": none
    converged_profile: str = "converged"
    #: 05, 06: the large-deformation hyperelastic profile shown beside this one (its mesh the converged profile's
    #: when their chapter 1–3 settings agree); "": none
    physiological_profile: str = "physiological"
    #: 06: the hyperelastic laws (``data/hyperelastic_laws.csv``) the physiological profile is also solved with, on its
    #: finest mesh, as rows of its sensitivity (empty: none)
    physiological_laws: tuple[str, ...] = ("chokhandre2012_ogden", "paper_neo_hooke")
    #: 06, for a profile with a refined sole: its mesh-convergence levels, (plantar edge mm, largest tet mm³) each,
    #: the sole and the volume refined together (empty: no such study)
    sole_convergence_levels: tuple[tuple[float, float], ...] = ()
    #: 06, for a profile with the area penalty: its penalty study toward the rigid limit (Pa/m; empty: none)
    penalty_levels_Pa_per_m: tuple[float, ...] = ()


@dataclass(frozen=True)
class Profile:
    """Every stage's settings of one profile."""
    name: str = "paper"
    surface: SurfaceParams = field(default_factory=SurfaceParams)
    connective: ConnectiveParams = field(default_factory=ConnectiveParams)
    mesh: MeshParams = field(default_factory=MeshParams)
    node_sets: NodeSetParams = field(default_factory=NodeSetParams)
    standing: StandingParams = field(default_factory=StandingParams)
    surgery: SweepParams = field(default_factory=SweepParams)
    book: BookParams = field(default_factory=BookParams)

    def settings(self) -> Settings:
        """The settings a surgical variant is built with (chapters 1–5 of this profile)."""
        return Settings(self.surface, self.connective, self.mesh, self.node_sets, self.standing)


#: Profile section → its settings dataclass (the fields of :class:`Profile` but its name).
SECTIONS: dict[str, type] = {f.name: f.default_factory for f in dataclasses.fields(Profile) if f.name != "name"}


def profile_path(name_or_path: str | Path) -> Path:
    """``params/<name>.yaml`` for a profile name, or the path itself when it names a file."""
    text = str(name_or_path)
    if text.endswith((".yaml", ".yml")) or "/" in text:
        return Path(text)
    return paths.PARAMS / f"{text}.yaml"


def _coerce(value, default, where: str):
    """``value`` in the type of ``default`` (lists become tuples; ints are floats where floats are asked)."""
    if dataclasses.is_dataclass(default):
        if not isinstance(value, dict):
            raise ProfileError(f"{where}: expected a mapping of {type(default).__name__}'s fields, got {value!r}")
        return _build(type(default), value, where, base=default)
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ProfileError(f"{where}: expected true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ProfileError(f"{where}: expected an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ProfileError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ProfileError(f"{where}: expected a string, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise ProfileError(f"{where}: expected a list, got {value!r}")
        return tuple(tuple(v) if isinstance(v, list) else v for v in value)
    return value


def _build(cls: type, values: dict, where: str, base=None):
    """``cls`` from ``values`` (a section of the profile) over ``base`` (default: the class defaults)."""
    base = base if base is not None else cls()
    known = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ProfileError(f"{where}: unknown key {unknown[0]!r} of {cls.__name__}; the known keys are "
                           f"{', '.join(known)}")
    changes = {k: _coerce(v, getattr(base, k), f"{where}.{k}") for k, v in values.items()}
    return dataclasses.replace(base, **changes)


def _merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for key, value in extra.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _bases(names, path: Path, seen: tuple[Path, ...] = ()) -> dict:
    """The merged sections of the profiles a profile names under ``base`` (a name or a list, merged in order, each
    with its own bases), so that a profile states only what it changes and no value is copied."""
    out: dict = {}
    for name in [names] if isinstance(names, str) else list(names):
        base = profile_path(name)
        if base in seen or base == path:
            raise ProfileError(f"{path}: base profile {name!r} includes itself")
        try:
            data = yaml.safe_load(base.read_text()) or {}
        except (FileNotFoundError, yaml.YAMLError) as exc:
            raise ProfileError(f"{path}: base profile {name!r} cannot be read ({exc})") from None
        data.pop("profile", None)
        out = _merge(out, _merge(_bases(data.pop("base", []), base, seen + (path,)), data))
    return out


def load_profile(name_or_path: str | Path = "paper", overrides: dict | None = None) -> Profile:
    """The :class:`Profile` of ``params/<name>.yaml`` (or of a YAML file's path), with ``overrides`` (the same
    nested layout, e.g. ``{"standing": {"dt_s": 1e-3}}``) applied on top. Raises :class:`ProfileError` naming the
    file and the key for a missing file, YAML syntax, an unknown section or key, or a value of the wrong type."""
    path = profile_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except FileNotFoundError:
        known = ", ".join(sorted(p.stem for p in paths.PARAMS.glob("*.yaml")))
        raise ProfileError(f"{path}: no such profile (the project's profiles: {known})") from None
    except yaml.YAMLError as exc:
        raise ProfileError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from exc
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: a profile is a mapping of sections, got {type(data).__name__}")
    data = _merge(_bases(data.pop("base", []), path), data)
    data = _merge(data, overrides or {})
    name = data.pop("profile", path.stem)
    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise ProfileError(f"{path}: unknown section {unknown[0]!r}; the sections are profile, "
                           f"{', '.join(SECTIONS)}")
    sections = {s: _coerce(data.get(s) or {}, cls(), f"{path}: {s}") for s, cls in SECTIONS.items()}
    return Profile(name=str(name), **sections)
