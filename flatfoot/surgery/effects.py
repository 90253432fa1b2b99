"""A sweep's effects against the pipeline's own noise (issue 35 §3–4): each operation's change from no surgery, the
noise band each figure has when nothing is operated, and the published trends judged only by changes beyond it.

The **noise runs** are shams with tiny, stated perturbations (``noise_<k>`` rows of the sweep: a sub-micrometre
tuberosity shift and a sub-micrometre jitter of every free node, :func:`flatfoot.surgery.planning.noise_variants`);
a figure's **noise band** is the largest change any of them makes from no surgery. An effect counts when it exceeds
``factor`` (2) times its figure's band; a figure without noise runs has no band and no effect counts.

The published trends are the rows of ``data/surgical_trends.csv`` (trend, operation, figure, direction, the
published numbers and the source). Each is judged on the sweep table: **reproduced** when every size of the
operation changes the figure beyond the noise in the published direction (for ``rises`` / ``falls`` also
monotonically with the size), **contradicted** when any size changes it beyond the noise the other way, **within
noise** when no size changes it beyond the noise, **partly** otherwise. ``lcl_below_mco``: the largest LCL
lowering beyond the largest MCO lowering by more than the band.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from flatfoot.io import paths

#: operations that are surgery (candidates for the best variant and the trends)
SURGERY = ("mco", "lcl")
DIRECTIONS = ("rises", "falls", "lcl_below_mco")


def noise_band(table: pd.DataFrame, figures: list[str]) -> pd.Series:
    """Per figure: the largest |noise run − no surgery| over the ``noise`` rows (NaN without them or without the
    ``none`` row)."""
    noise = table[table.operation == "noise"]
    if not len(noise) or "none" not in table.index:
        return pd.Series(np.nan, index=pd.Index(figures, name="figure"), name="noise_band")
    base = table.loc["none", figures].astype(float)
    band = (noise[figures].astype(float) - base).abs().max(axis=0)
    return band.rename("noise_band").rename_axis("figure")


def relative_pct(change: pd.Series | float, base: pd.Series | float):
    """100 · |change| / |base| (0 where both are 0, inf where only the base is)."""
    change, base = np.abs(np.asarray(change, float)), np.abs(np.asarray(base, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(change == 0, 0.0, 100 * change / base)


def changes(table: pd.DataFrame, figures: list[str]) -> pd.DataFrame:
    """(figure × variant) each variant's value minus no surgery's, for the sham and every operation."""
    cols = [v for v in table.index if table.loc[v, "operation"] in ("sham",) + SURGERY]
    base = table.loc["none", figures].astype(float)
    return pd.DataFrame({v: table.loc[v, figures].astype(float) - base for v in cols},
                        index=pd.Index(figures, name="figure"))


def effects(table: pd.DataFrame, figures: list[str], factor: float = 2.0) -> pd.DataFrame:
    """Per figure: no surgery's value, the noise band (absolute and % of no surgery), the sham's change and each
    operation's change, and ``n_beyond_noise``: how many operations change it by more than ``factor`` × band."""
    ch = changes(table, figures)
    band = noise_band(table, figures)
    out = pd.DataFrame({"none": table.loc["none", figures].astype(float), "noise_band": band})
    out["noise_band_pct"] = relative_pct(band, out["none"])
    out = out.join(ch)
    ops = [v for v in ch if table.loc[v, "operation"] in SURGERY]
    out["n_beyond_noise"] = beyond(ch[ops], band, factor).sum(axis=1) if ops else 0
    return out


def beyond(ch: pd.DataFrame, band: pd.Series, factor: float = 2.0) -> pd.DataFrame:
    """Which changes exceed ``factor`` × their figure's band (none where the band is unknown)."""
    limit = factor * band.reindex(ch.index).to_numpy(float)[:, None]
    with np.errstate(invalid="ignore"):
        return pd.DataFrame(np.abs(ch.to_numpy(float)) > limit, index=ch.index, columns=ch.columns)


def labelled(table: pd.DataFrame, eff: pd.DataFrame, factor: float = 2.0) -> pd.DataFrame:
    """The effects as text, "change ± band", an asterisk where beyond ``factor`` × band: for the book's table."""
    cols = [c for c in eff.columns if c in table.index]
    out = pd.DataFrame(index=eff.index)
    for c in cols:
        hit = np.abs(eff[c]) > factor * eff.noise_band
        out[table.loc[c, "label"]] = [f"{v:+.3g} ± {b:.2g}" + (" *" if h else "")
                                      for v, b, h in zip(eff[c], eff.noise_band, hit)]
    return out


def trends(table: pd.DataFrame, factor: float = 2.0, path=None) -> pd.DataFrame:
    """Each published trend of ``data/surgical_trends.csv`` judged on the sweep ``table`` (see the module's text):
    the model's values, its verdict and whether it was tested (all the operation's sizes, no surgery and a noise
    band present)."""
    tab = pd.read_csv(path or paths.DATA / "surgical_trends.csv")
    bad = sorted(set(tab.direction) - set(DIRECTIONS))
    if bad:
        raise ValueError(f"{path or 'data/surgical_trends.csv'}: unknown direction(s) {bad}; use "
                         + ", ".join(DIRECTIONS))
    rows = []
    for r in tab.itertuples():
        ops = table[(table.operation == r.operation) & table.checks_pass.astype(bool)].sort_values("size_mm")
        fig = r.figure
        have = fig in table and "none" in table.index and len(ops) > 0
        band = float(noise_band(table, [fig]).iloc[0]) if have else np.nan
        ch = ops[fig].astype(float).to_numpy() - float(table.loc["none", fig]) if have else np.array([])
        tested = bool(have and np.isfinite(band) and np.isfinite(ch).all())
        verdict, shown = "not tested", "not run"
        if tested and r.direction in ("rises", "falls"):
            sign = 1 if r.direction == "rises" else -1
            big = np.abs(ch) > factor * band
            mono = bool(np.all(sign * np.diff(np.r_[0.0, ch]) > 0))
            if np.any(big & (sign * ch < 0)):
                verdict = "contradicted"
            elif not big.any():
                verdict = "within noise"
            else:
                verdict = "reproduced" if big.all() and mono else "partly"
            shown = "; ".join(f"{lab} {c:+.3g}" for lab, c in zip(ops.label, ch)) + f" (band ±{band:.2g})"
        elif tested:
            mco = table[(table.operation == "mco") & table.checks_pass.astype(bool)]
            tested = len(mco) > 0 and np.isfinite(mco[fig].astype(float)).all()
            if tested:
                d_mco = float(mco[fig].astype(float).min()) - float(table.loc["none", fig])
                gap = float(ch.min()) - d_mco
                verdict = ("reproduced" if gap < -factor * band else "contradicted" if gap > factor * band
                           else "within noise")
                shown = f"largest LCL change {ch.min():+.3g}, largest MCO change {d_mco:+.3g} (band ±{band:.2g})"
        rows.append({"trend": r.trend, "figure": fig, "published": r.published, "source": r.source,
                     "model": shown, "verdict": verdict, "tested": bool(tested)})
    return pd.DataFrame(rows).set_index("trend")


def best_variant(table: pd.DataFrame, criterion: str = "joint_von_mises_mean_kPa", factor: float = 2.0
                 ) -> tuple[str, bool]:
    """The operation (MCO or LCL) with the lowest ``criterion`` among those whose physics checks pass, and whether
    the choice stands above the noise: it lowers the criterion from no surgery by more than ``factor`` × band and
    leads every other operation by more than that (no band: False). Raises if no operation qualifies."""
    ops = table[table.operation.isin(SURGERY) & table.checks_pass.astype(bool) & np.isfinite(table[criterion])]
    if not len(ops):
        raise ValueError(f"no operation passed its physics checks with a finite {criterion}")
    best = str(ops[criterion].idxmin())
    band = float(noise_band(table, [criterion]).iloc[0]) if "none" in table.index else np.nan
    if not np.isfinite(band):
        return best, False
    lead = np.sort(ops[criterion].astype(float).to_numpy())
    relief = float(table.loc["none", criterion]) - lead[0]
    clear = relief > factor * band and (len(lead) < 2 or lead[1] - lead[0] > factor * band)
    return best, bool(clear)
