"""Profiles are the one source of parameter values: defaults = the paper profile, and bad files are refused clearly."""

from __future__ import annotations

import dataclasses

import pytest
import yaml

from flatfoot import config
from flatfoot.io import paths


def test_the_dataclass_defaults_are_the_paper_profiles_values():
    """A run by hand without a profile computes the paper's model: every value params/paper.yaml sets is also its
    dataclass's default, section by section."""
    paper = config.load_profile("paper")
    assert paper == config.Profile(name="paper")
    data = yaml.safe_load((paths.PARAMS / "paper.yaml").read_text())
    set_keys = {(s, k) for s, v in data.items() if isinstance(v, dict) for k in v}
    assert len(set_keys) >= 30  # the file does state the paper's choices, not only inherit them
    for section, key in set_keys:
        assert getattr(getattr(paper, section), key) == getattr(getattr(config.Profile(), section), key)


def test_a_changed_default_breaks_the_agreement(tmp_path):
    """The check above can fail: a profile that differs from a default in one key is not the default profile."""
    path = tmp_path / "other.yaml"
    path.write_text("profile: other\nmesh:\n  radius_edge: 2.5\n")
    other = config.load_profile(path)
    assert other != config.Profile(name="other") and other.mesh.radius_edge == 2.5
    assert dataclasses.replace(other, mesh=config.Profile().mesh) == config.Profile(name="other")


def test_every_profile_of_the_project_loads_and_the_ci_profile_is_smaller():
    ci, paper = config.load_profile("ci"), config.load_profile("paper")
    assert ci.name == "ci" and ci.surface.surface_node_budget < paper.surface.surface_node_budget
    assert ci.book.surgery_variants == ("none", "sham", "lcl_8")
    assert isinstance(ci.book.convergence_max_volume_mm3, tuple)
    assert ci.standing == paper.standing  # the ci profile changes sizes, not the physics


@pytest.mark.parametrize("text, first_words", [
    ("mesh:\n  radius_edg: 3.0\n", "unknown key 'radius_edg' of MeshParams; the known keys are radius_edge"),
    ("meshes:\n  radius_edge: 3.0\n", "unknown section 'meshes'; the sections are profile, surface"),
    ("surface:\n  surface_node_budget: many\n", "surface.surface_node_budget: expected an integer, got 'many'"),
    ("standing:\n  dt_s: [1, 2]\n", "standing.dt_s: expected a number"),
    ("book:\n  step_check: 1\n", "book.step_check: expected true or false, got 1"),
    ("surface: 3\n", "surface: expected a mapping of SurfaceParams's fields"),
    ("mesh: {radius_edge: 3.0\n", "not valid YAML"),
    ("connective:\n  tendon:\n    voxel_mmm: 1.0\n", "connective.tendon: unknown key 'voxel_mmm' of RouteParams"),
])
def test_a_bad_profile_is_refused_naming_the_file_and_the_key(tmp_path, text, first_words):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(config.ProfileError) as err:
        config.load_profile(path)
    assert str(err.value).startswith(str(path)) and first_words in str(err.value)


def test_a_missing_profile_names_the_projects_profiles():
    with pytest.raises(config.ProfileError, match=r"no such profile \(the project's profiles: .*ci.*paper"):
        config.load_profile("papr")


def test_overrides_change_only_the_keys_they_name_and_are_checked_like_the_file():
    p = config.load_profile("ci", {"standing": {"dt_s": 1e-3}, "connective": {"tendon": {"voxel_mm": 1.0}}})
    ci = config.load_profile("ci")
    assert p.standing.dt_s == 1e-3 and p.standing.t_end_s == ci.standing.t_end_s
    assert p.connective.tendon.voxel_mm == 1.0
    assert p.connective.tendon.max_ring_spacing_mm == ci.connective.tendon.max_ring_spacing_mm == 12.0
    with pytest.raises(config.ProfileError, match="unknown key 'dt'"):
        config.load_profile("ci", {"standing": {"dt": 1e-3}})


def test_the_settings_of_a_variant_are_the_profiles_sections():
    p = config.load_profile("ci")
    s = p.settings()
    assert (s.surface, s.connective, s.mesh, s.node_sets, s.standing) == (p.surface, p.connective, p.mesh,
                                                                          p.node_sets, p.standing)


def test_a_profile_names_its_bases_and_states_only_what_it_changes():
    """ci_converged = ci's sizes with the converged profile's choices: nothing copied, each value from one file."""
    ci, conv, both = (config.load_profile(n) for n in ("ci", "converged", "ci_converged"))
    assert both.surface == ci.surface and both.connective == ci.connective
    assert both.standing == conv.standing and both.standing != ci.standing
    assert both.mesh.radius_edge == ci.mesh.radius_edge
    assert both.mesh.plantar_edge_mm == 9.0 != conv.mesh.plantar_edge_mm
    assert both.book.hertz_levels == ci.book.hertz_levels and both.book.converged_profile == ""
    assert conv.standing.soft_tissue_element == "nodal_pressure_tet4" and conv.standing.ground_rotates is True
    assert conv.surface == config.load_profile("paper").surface  # chapters 1–2 shared with the paper book


def test_a_base_that_includes_itself_or_is_missing_is_refused(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text(f"base: {b}\n")
    b.write_text(f"base: {a}\n")
    with pytest.raises(config.ProfileError, match="includes itself"):
        config.load_profile(a)
    a.write_text(f"base: {tmp_path / 'none.yaml'}\n")
    with pytest.raises(config.ProfileError, match="base profile .* cannot be read"):
        config.load_profile(a)
