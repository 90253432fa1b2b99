"""Cohorts (issue 36 §2): the tasks' dependencies, their keys (a finished cohort runs nothing again; a changed input
re-runs that patient only), failures as rows naming patient, variant and stage. The stages here are stand-ins that
count their calls (the real ones take minutes; `flatfoot cohort` on the default foot and the phantom is in the
book's page on cohorts), run by the in-process executor."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from flatfoot import cohort, config, pipeline
from flatfoot.surgery import planning


@pytest.fixture
def two_patients(phantom_dir, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    shutil.copytree(phantom_dir, a)
    shutil.copytree(phantom_dir, b)
    for folder, pid in ((a, "pa"), (b, "pb")):
        toml = folder / "patient.toml"
        toml.write_text(toml.read_text().replace('id = "phantom"', f'id = "{pid}"'))
    return a, b


@pytest.fixture
def stand_ins(monkeypatch):
    """Stage and variant functions that write a file where the real ones write and count their calls."""
    calls = []

    def stage(name):
        def run(p, *args, **kwargs):
            folder = next(a for a in args if hasattr(a, "mkdir"))
            if name == "connective" and p.id == "pb" and getattr(stage, "break_pb", False):
                raise RuntimeError("structures.csv: 3 ligaments could not be placed\nand more")
            calls.append((p.id, name))
            (folder / f"{name}.done").write_text("1")
        return run

    def variant(patient_folder, v, settings, folder, reuse=None, params=None, **kwargs):
        calls.append((Path(patient_folder).name, v.name))  # the folder's name: a or b
        row = {"variant": v.name, "peak_pressure_kPa": 100.0 + v.size_mm, "checks_pass": True, "error": "",
               "time_total_s": 1.0}
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "figures.json").write_text(json.dumps(row))
        return row

    monkeypatch.setattr(pipeline, "run_surfaces", stage("surfaces"))
    monkeypatch.setattr(pipeline, "run_connective", stage("connective"))
    monkeypatch.setattr(pipeline, "run_mesh", lambda s, c, settings, folder, patient=None, mirrored=False:
                        stage("mesh")(patient, folder))
    monkeypatch.setattr(pipeline, "load_stage", lambda *a, **k: None)
    monkeypatch.setattr(planning, "run_variant", variant)
    return calls, stage


def _run(patients, root, variants=("none", "lcl_8")):
    prof = config.load_profile("ci")
    return cohort.run(list(patients), list(variants), prof.settings(), root, prof.surgery, workers=1, progress=False)


def test_every_patient_and_variant_runs_once_after_its_stages_and_a_second_run_runs_nothing(two_patients, stand_ins,
                                                                                            tmp_path):
    calls, _ = stand_ins
    t = _run(two_patients, tmp_path / "build")
    assert list(zip(t.patient, t.variant)) == [("pa", "none"), ("pa", "lcl_8"), ("pb", "none"), ("pb", "lcl_8")]
    assert calls[:3] == [("pa", "surfaces"), ("pa", "connective"), ("pa", "mesh")]  # the stages in order
    assert len(calls) == 2 * 3 + 4 and t.attrs["n_tasks_run"] == 10 == t.attrs["n_tasks"]
    assert list(t.peak_pressure_kPa) == [100.0, 108.0, 100.0, 108.0] and not t.error.astype(bool).any()
    assert t.attrs["executor"] == "serial"
    calls.clear()
    again = _run(two_patients, tmp_path / "build")
    assert calls == [] and again.attrs["n_tasks_run"] == 0  # every key matches a finished result
    assert list(again.peak_pressure_kPa) == list(t.peak_pressure_kPa) and not again.variant_ran.any()


def test_a_changed_input_re_runs_only_that_patient_and_a_new_variant_only_itself(two_patients, stand_ins, tmp_path):
    calls, _ = stand_ins
    _run(two_patients, tmp_path / "build")
    calls.clear()
    toml = two_patients[1] / "patient.toml"
    toml.write_text(toml.read_text().replace("body_mass_kg = ", "body_mass_kg =  "))  # same values, new bytes
    _run(two_patients, tmp_path / "build", ("none", "lcl_8", "mco_4"))
    assert sorted(calls) == sorted([("pb", "surfaces"), ("pb", "connective"), ("pb", "mesh"), ("b", "none"),
                                    ("b", "lcl_8"), ("b", "mco_4"), ("a", "mco_4")])


def test_a_failing_stage_is_a_row_naming_patient_variant_and_stage_and_the_others_finish(two_patients, stand_ins,
                                                                                        tmp_path):
    calls, stage = stand_ins
    stage.break_pb = True
    t = _run(two_patients, tmp_path / "build")
    bad = t[t.patient == "pb"]
    assert list(bad.failed_stage) == ["connective", "connective"]
    assert list(bad.error) == ["RuntimeError: structures.csv: 3 ligaments could not be placed"] * 2
    assert ("pb", "mesh") not in calls and not any(c[0] == "b" for c in calls)  # nothing after it ran
    good = t[t.patient == "pa"]
    assert list(good.failed_stage) == ["", ""] and good.checks_pass.all()


def test_a_cohort_refuses_unknown_variants_and_two_patients_with_one_id(two_patients, phantom_dir, tmp_path):
    prof = config.load_profile("ci")
    with pytest.raises(ValueError, match=r"unknown variant\(s\) \['mco_5'\]"):
        cohort.run([two_patients[0]], ["mco_5"], prof.settings(), tmp_path, prof.surgery, workers=1, progress=False)
    with pytest.raises(ValueError, match="patient id 'phantom' is also"):
        cohort.run([phantom_dir, phantom_dir], ["none"], prof.settings(), tmp_path, prof.surgery, workers=1,
                   progress=False)
