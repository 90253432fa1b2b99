"""Validation of balanced standing (issue 7 §4): this model's figures beside the paper's and the literature's
(``data/validation_targets.csv``, each with its source), one-factor-at-a-time sensitivity over the modelling
choices (``data/sensitivity_factors.csv``) and mesh convergence.

Every study row is one :func:`flatfoot.standing.run`; the tables are tidy (one row per run) so that the book can
draw them and ``summary.json`` can point at them.
"""

from __future__ import annotations

import dataclasses
import sys
import uuid
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from flatfoot.interfaces import cluster
from flatfoot.io import paths
from flatfoot.standing import StandingParams

#: The figures every study reports, in this order.
METRICS = ("peak_pressure_kPa", "sensor_peak_pressure_kPa", "contact_area_cm2", "rearfoot_share_pct",
           "midfoot_share_pct", "forefoot_share_pct", "toes_share_pct", "arch_index")


def load_targets(path: str | Path | None = None) -> pd.DataFrame:
    """The validation targets: quantity, summary key, unit, band [low, high] (a single value: low = high), kind
    (paper / literature) and source."""
    path = Path(path or paths.DATA / "validation_targets.csv")
    t = pd.read_csv(path)
    need = {"quantity", "key", "unit", "low", "high", "kind", "source"}
    if not need <= set(t.columns):
        raise ValueError(f"{path}: columns {sorted(need - set(t.columns))} missing")
    bad = t[~(t.low <= t.high)]
    if len(bad):
        raise ValueError(f"{path}: low > high (or not numbers) for {list(bad.quantity)}")
    return t


def compare(figures: dict, targets: pd.DataFrame) -> pd.DataFrame:
    """One row per target: this model's value, the band, whether the value lies in it, and the value's distance
    from the band in % of the band's nearer edge (0 inside)."""
    rows = []
    for t in targets.itertuples():
        if t.key not in figures:
            raise KeyError(f"no figure '{t.key}' for the target '{t.quantity}'")
        x = float(figures[t.key])
        edge = t.low if x < t.low else t.high if x > t.high else x
        rows.append({"quantity": t.quantity, "this model": x,
                     "target": f"{t.low:g}" if t.low == t.high else f"{t.low:g}–{t.high:g}", "unit": t.unit,
                     "within": bool(t.low <= x <= t.high), "off_by_pct": 100 * (x - edge) / abs(edge) if edge else 0.0,
                     "kind": t.kind, "source": t.source})
    return pd.DataFrame(rows)


@dataclasses.dataclass(frozen=True)
class Factor:
    """One factor of the sensitivity study: a :class:`~flatfoot.standing.StandingParams` field and the values tried
    besides the base."""
    name: str
    parameter: str
    values: tuple
    note: str = ""
    kind: str = "physical"  #: "physical" (what the answer should depend on) or "numerical" (how it is computed)


def _typed(parameter: str, text: str):
    kinds = {f.name: f.type for f in dataclasses.fields(StandingParams)}
    if parameter not in kinds:
        raise ValueError(f"sensitivity factor parameter '{parameter}' is not a StandingParams field "
                         f"({', '.join(kinds)})")
    kind = kinds[parameter]
    if kind == "bool":
        if text.strip().lower() not in ("true", "false"):
            raise ValueError(f"sensitivity factor '{parameter}': {text!r} is not true/false")
        return text.strip().lower() == "true"
    return text.strip() if kind == "str" else float(text)


#: a factor's kind: the model's physics, the time integration's numbers, or how the foot is discretised
KINDS = ("physical", "numerical", "discretisation")


def load_factors(path: str | Path | None = None) -> list[Factor]:
    """The factors of ``data/sensitivity_factors.csv`` (columns factor, kind, parameter, low, high, note; high may
    be empty for a factor with one alternative)."""
    path = Path(path or paths.DATA / "sensitivity_factors.csv")
    t = pd.read_csv(path, dtype=str, keep_default_na=False)
    out = []
    for r in t.itertuples():
        values = tuple(_typed(r.parameter, v) for v in (r.low, r.high) if v.strip())
        if not values:
            raise ValueError(f"{path}: factor '{r.factor}' has no value to try")
        if r.kind not in KINDS:
            raise ValueError(f"{path}: factor '{r.factor}': kind must be one of {', '.join(KINDS)}, got {r.kind!r}")
        out.append(Factor(r.factor, r.parameter, values, r.note, r.kind))
    return out


def run_all(fn: Callable, jobs: list, labels: list[str], what: str, executor: cluster.Executor | None = None,
            on_done: Callable | None = None, fail: bool = True, progress: bool = True) -> list:
    """``fn(job)`` for each of a study's ``jobs``: as tasks ``<what>-<study id>-<i>`` of ``executor`` (a
    :class:`~flatfoot.interfaces.cluster.Executor`; ``fn`` and the jobs then travel to its workers, so they hold
    picklable values only), or one after the other in this process (``executor`` None or in-process, each run's
    label printed as it starts). ``on_done(label, result)`` as each run finishes. A run that raises: with ``fail``,
    the study stops with an error naming it and the run (on an executor, when the other runs have finished); else
    its :class:`~flatfoot.interfaces.cluster.Failure` is its result."""
    if executor is None or executor.client is None:  # here: each run's own traceback, under the study's name
        out = []
        for label, job in zip(labels, jobs):
            if progress:
                print(f"  {what}: {label}", file=sys.stderr, flush=True)
            try:
                r = fn(job)
            except Exception as exc:  # a run's failure is named, or is its row
                if fail:
                    raise StudyError(f"{what} run '{label}': {cluster.first_line(exc)}") from exc
                r = cluster.Failure(label, cluster.first_line(exc))
            out.append(r)
            if on_done is not None:
                on_done(label, r)
        return out
    study_id = uuid.uuid4().hex[:8]  # a key held by the scheduler is its finished result: one study's keys each
    by_key = {f"{what.replace(' ', '_')}-{study_id}-{i}": label for i, label in enumerate(labels)}
    out = executor.map(fn, jobs, keys=list(by_key), retries=0,  # a run that raises would raise again
                       on_done=None if on_done is None else (lambda k, r: on_done(by_key[k], r)))
    bad = [(label, r) for label, r in zip(labels, out) if isinstance(r, cluster.Failure)]
    if fail and bad:
        raise StudyError(f"{what}: {len(bad)} of {len(jobs)} runs failed; run '{bad[0][0]}': {bad[0][1].error}")
    return out


class StudyError(RuntimeError):
    """A study's run failed: names the study, the run and the error's first line."""


def one_at_a_time(run: Callable[[StandingParams], dict], base: StandingParams, factors: list[Factor],
                  base_figures: dict | None = None, progress: bool = True,
                  executor: cluster.Executor | None = None) -> pd.DataFrame:
    """The base run (or its ``base_figures``, when it has been run already) and one run per factor value with every
    other parameter at the base; one row per run with the factor, its setting and the run's figures. The runs go
    through :func:`run_all` (on ``executor``, or here one after the other)."""
    runs = [(f, v) for f in factors for v in f.values if getattr(base, f.parameter) != v]
    settings = [f"{v:g}" if isinstance(v, float) else str(v) for _, v in runs]
    rows = [{"factor": "base", "parameter": "", "setting": "base", **(base_figures or run(base))}]
    figures = run_all(run, [dataclasses.replace(base, **{f.parameter: v}) for f, v in runs],
                      [f"{f.name} = {s}" for (f, _), s in zip(runs, settings)], "sensitivity", executor,
                      progress=progress)
    rows += [{"factor": f.name, "parameter": f.parameter, "setting": s, **r}
             for (f, _), s, r in zip(runs, settings, figures)]
    return pd.DataFrame(rows)


def relative_change(table: pd.DataFrame, metrics=METRICS) -> pd.DataFrame:
    """Each run's change from the base run, in % of the base value (the base value 0: the absolute change)."""
    base = table.iloc[0]
    out = table[["factor", "parameter", "setting"]].copy()
    for m in metrics:
        b = float(base[m])
        out[m] = (table[m] - b) / abs(b) * 100 if b else table[m] - b
    return out


def settle_time(t_s: np.ndarray, contact_N: np.ndarray, weight_N: float, tol: float = 0.01) -> float:
    """The first recorded time after which the contact force stays within ``tol`` × ``weight_N`` of the weight at
    every later record (NaN if it is not there at the last record)."""
    t_s, contact_N = np.asarray(t_s, float), np.asarray(contact_N, float)
    bad = np.abs(contact_N - weight_N) > tol * weight_N
    if not bad.any():
        return float(t_s[0])
    last = int(np.flatnonzero(bad)[-1])
    return float(t_s[last + 1]) if last + 1 < len(t_s) else float("nan")


def convergence_rate(h: np.ndarray, values: np.ndarray) -> dict:
    """Richardson estimate from three levels of mesh size h (coarse to fine, constant ratio not required): the
    observed order p from |q₁ − q₂| / |q₂ − q₃| = (h₁^p − h₂^p)/(h₂^p − h₃^p), solved by bisection, and the
    extrapolated value q∞ = q₃ + (q₃ − q₂)·h₃^p/(h₂^p − h₃^p). NaN where the differences do not shrink."""
    h, q = np.asarray(h, float), np.asarray(values, float)
    if len(h) != 3 or not (h[0] > h[1] > h[2] > 0):
        raise ValueError("three levels, coarse to fine (h decreasing)")
    d1, d2 = q[0] - q[1], q[1] - q[2]
    if d2 == 0 or d1 == 0 or np.sign(d1) != np.sign(d2) or abs(d2) >= abs(d1):
        return {"order": float("nan"), "extrapolated": float("nan"), "change_last_pct":
                100 * abs(d2) / abs(q[2]) if q[2] else float("nan")}
    target = abs(d1 / d2)

    def ratio(p):
        return (h[0] ** p - h[1] ** p) / (h[1] ** p - h[2] ** p)

    lo, hi = 1e-3, 10.0
    if not (ratio(lo) <= target <= ratio(hi)):
        p = float("nan")
    else:
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ratio(mid) < target else (lo, mid)
        p = 0.5 * (lo + hi)
    ext = q[2] - d2 * h[2] ** p / (h[1] ** p - h[2] ** p) if np.isfinite(p) else float("nan")
    return {"order": p, "extrapolated": float(ext), "change_last_pct": 100 * abs(d2) / abs(q[2])}
