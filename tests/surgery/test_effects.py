"""Effects against the noise (issue 35 §3–4): the noise band, what counts beyond it, the trends' verdicts and the
best variant's standing, on sweep tables whose answers are known."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from flatfoot.surgery import effects


def _table(medial, joint, noise_medial=(30.2, 29.9), noise_joint=(10.1, 9.95)):
    names = ["none", "sham", "mco_4", "mco_8", "mco_12", "lcl_6", "lcl_8", "lcl_10", "noise_1", "noise_2"]
    ops = ["none", "sham", "mco", "mco", "mco", "lcl", "lcl", "lcl", "noise", "noise"]
    sizes = [0, 0, 4, 8, 12, 6, 8, 10, 1e-4, -2e-4]
    return pd.DataFrame({"operation": ops, "size_mm": sizes, "label": names,
                         "medial_forefoot_share_pct": [medial[0], medial[0], *medial[1:], *noise_medial],
                         "joint_von_mises_mean_kPa": [joint[0], joint[0], *joint[1:], *noise_joint],
                         "checks_pass": True}, index=names)


def test_the_noise_band_is_the_largest_change_of_a_noise_run():
    t = _table([30, 28, 26, 25, 29, 29, 29], [10, 9, 8, 7, 6, 5, 9.5])
    band = effects.noise_band(t, ["medial_forefoot_share_pct", "joint_von_mises_mean_kPa"])
    assert band["medial_forefoot_share_pct"] == pytest.approx(0.2)
    assert band["joint_von_mises_mean_kPa"] == pytest.approx(0.1)
    assert effects.noise_band(t[t.operation != "noise"], ["joint_von_mises_mean_kPa"]).isna().all()


def test_an_effect_counts_only_beyond_twice_the_band():
    t = _table([30, 29.7, 29.5, 25, 29, 29, 29], [10, 9, 8, 7, 6, 5, 9.85])
    eff = effects.effects(t, ["medial_forefoot_share_pct", "joint_von_mises_mean_kPa"])
    assert eff.loc["medial_forefoot_share_pct", "sham"] == 0.0 and eff.loc["joint_von_mises_mean_kPa", "sham"] == 0
    assert eff.loc["joint_von_mises_mean_kPa", "noise_band_pct"] == pytest.approx(1.0)
    # medial, band 0.2: −0.3 and −0.5 are within 0.4 except −0.5; −5, −1, −1, −1 beyond → 5 of 6
    assert eff.loc["medial_forefoot_share_pct", "n_beyond_noise"] == 5
    # joint, band 0.1: every change but LCL 10's −0.15 is beyond 0.2 → 5
    assert eff.loc["joint_von_mises_mean_kPa", "n_beyond_noise"] == 5
    text = effects.labelled(t, eff)
    assert text.loc["joint_von_mises_mean_kPa", "mco_4"] == "-1 ± 0.1 *"
    assert text.loc["joint_von_mises_mean_kPa", "lcl_10"] == "-0.15 ± 0.1"
    without = effects.effects(t[t.operation != "noise"], ["joint_von_mises_mean_kPa"])
    assert (without.n_beyond_noise == 0).all()  # no band: nothing counts


def test_relative_change_is_zero_only_for_no_change():
    assert list(effects.relative_pct([0.0, 1.0, 0.0, 2.0], [0.0, 0.0, 5.0, -4.0])) == [0.0, np.inf, 0.0, 50.0]


def _verdicts(t):
    return effects.trends(t).verdict.to_dict()


def test_the_trends_verdicts_use_the_band_and_the_direction():
    t = _table([30, 28, 26, 25, 29, 29, 29], [10, 9, 8, 7, 6, 5, 9.5])
    t["lateral_forefoot_share_pct"] = [20, 20, 21, 22, 23, 20.05, 19, 21, 20.01, 19.99]
    got = _verdicts(t)
    assert got["MCO: the medial forefoot share falls as the shift grows"] == "reproduced"
    assert got["MCO: the lateral forefoot share rises as the shift grows"] == "reproduced"
    assert got["MCO relieves the talonavicular joint"] == "reproduced"
    assert got["LCL relieves the talonavicular joint"] == "partly"  # 6, 5 beyond; 9.5 beyond but not monotonic
    assert got["LCL relieves the talonavicular joint more than MCO"] == "reproduced"  # −5 vs −3: 2 > 0.2
    assert got["LCL: the lateral forefoot share rises as the graft grows"] == "contradicted"  # LCL 8: −1
    assert got["LCL unloads the medial forefoot"] == "partly"  # −1 at each size: beyond, but not growing
    assert got["MCO: the medial arch rises (navicular height, standing)"] == "not tested"  # no such column


def test_a_trend_within_the_noise_is_said_so():
    t = _table([30, 30.1, 29.9, 30.05, 29, 29, 29], [10, 9, 8, 7, 6, 5, 9.5])
    assert _verdicts(t)["MCO: the medial forefoot share falls as the shift grows"] == "within noise"
    t.loc["mco_12", "checks_pass"] = False  # a failed variant is left out of the verdict
    assert _verdicts(t)["MCO: the medial forefoot share falls as the shift grows"] == "within noise"


def test_the_best_variant_stands_only_above_the_noise():
    t = _table([30, 28, 26, 25, 29, 29, 29], [10, 9, 8, 7, 6, 5, 9.5])
    assert effects.best_variant(t) == ("lcl_8", True)  # 5 kPa: relief 5 and lead 1 over lcl_6, band 0.1
    t.loc["lcl_6", "joint_von_mises_mean_kPa"] = 5.15  # lead 0.15 < 2 × 0.1
    assert effects.best_variant(t) == ("lcl_8", False)
    t.loc["lcl_8", "checks_pass"] = False
    assert effects.best_variant(t)[0] == "lcl_6"
    assert effects.best_variant(t[t.operation != "noise"]) == ("lcl_6", False)  # no band: no standing


def test_an_unknown_direction_is_refused_naming_the_file(tmp_path):
    f = tmp_path / "trends.csv"
    f.write_text("trend,operation,figure,direction,published,source\nx,mco,a,sideways,,\n")
    with pytest.raises(ValueError, match=r"trends\.csv.*sideways"):
        effects.trends(_table([30] * 7, [10] * 7), path=f)
