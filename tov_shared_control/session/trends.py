"""Trends of a long run: memory growth, CPU use, and drift of rates, late fractions and compute
times over windows, with a significance test on each fitted slope.

A drift fails when it is both large and real: the fitted change over the run loses more than
:data:`RATE_DRIFT_LIMIT` of the nominal rate or adds more than :data:`LATE_DRIFT_LIMIT` to a
late fraction, *and* the slope's one-sided p-value (t-test against zero towards "worse",
``n − 2`` degrees of freedom) is below :data:`DRIFT_SIGNIFICANCE`.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
from scipy.stats import linregress
from scipy.stats import t as student_t

MEMORY_GROWTH_LIMIT = 0.10   # relative RSS growth, last tenth against the second tenth
RATE_DRIFT_LIMIT = 0.05      # fitted rate change over the run, fraction of the nominal rate
LATE_DRIFT_LIMIT = 0.05      # fitted change of a late fraction over the run
DRIFT_SIGNIFICANCE = 0.01    # one-sided p-value below which a fitted drift is taken as real
LATE_FACTOR = 1.5            # a period is late when its stamp interval exceeds this many periods
WINDOW_S = 10.0
MIN_WINDOWS = 6
WARMUP_FRACTION = 0.1        # the first tenth of a run is warm-up


# -- memory and CPU ----------------------------------------------------------------------------
def memory_growth(t: Sequence[float], rss_kib_values: Sequence[float], start: float, end: float) -> dict[str, Any]:
    """Median RSS of the second tenth of ``[start, end]`` (after warm-up) and of the last tenth;
    ``growth`` = final / baseline − 1, ``passed`` if within :data:`MEMORY_GROWTH_LIMIT`."""
    t, rss = np.asarray(t, dtype=float), np.asarray(rss_kib_values, dtype=float)
    tenth = (end - start) * WARMUP_FRACTION
    baseline = rss[(t >= start + tenth) & (t <= start + 2 * tenth)]
    final = rss[(t >= end - tenth) & (t <= end)]
    if not len(baseline) or not len(final):
        return {"baseline_mib": None, "final_mib": None, "growth": None, "samples": int(len(t)), "passed": False}
    b, f = float(np.median(baseline)) / 1024, float(np.median(final)) / 1024
    growth = f / b - 1.0
    return {"baseline_mib": b, "final_mib": f, "growth": growth, "samples": int(len(t)),
            "passed": bool(growth <= MEMORY_GROWTH_LIMIT)}


def cpu_percent(t: Sequence[float], cpu: Sequence[float], start: float, end: float) -> float | None:
    """CPU use (% of one core) between the first and last sample inside ``[start, end]``."""
    t, cpu = np.asarray(t, dtype=float), np.asarray(cpu, dtype=float)
    inside = (t >= start) & (t <= end)
    if inside.sum() < 2:
        return None
    ti, ci = t[inside], cpu[inside]
    return float(100.0 * (ci[-1] - ci[0]) / (ti[-1] - ti[0]))


# -- drift over windows ------------------------------------------------------------------------
def windows(start: float, end: float) -> np.ndarray:
    """Window edges over ``[start, end]`` after warm-up: :data:`WINDOW_S` wide, narrower if
    fewer than :data:`MIN_WINDOWS` fit; a partial last window is dropped."""
    begin = start + WARMUP_FRACTION * (end - start)
    width = min(WINDOW_S, (end - begin) / MIN_WINDOWS)
    if not width > 0:
        return np.zeros(0)
    count = int((end - begin) / width + 1e-9)
    return begin + width * np.arange(count + 1)


def slope_per_minute(t: np.ndarray, y: np.ndarray) -> tuple[float, float] | None:
    """Least-squares slope of ``y`` against ``t`` (s), per minute, and its standard error, over
    the finite points: None under 2 points or with one time only; with exactly 2 the error is
    ``inf`` (a line through two points says nothing of its own scatter); 0 for a constant
    series, where scipy's error is nan (its correlation is undefined, the residual is zero)."""
    ok = np.isfinite(y)
    if ok.sum() < 2 or np.ptp(t[ok]) == 0:
        return None
    if np.ptp(y[ok]) == 0:
        return 0.0, (math.inf if ok.sum() == 2 else 0.0)
    fit = linregress(t[ok] / 60.0, y[ok])
    if ok.sum() == 2:
        return float(fit.slope), math.inf
    # nan where y's variance underflows (a constant series up to a denormal): no scatter
    return float(fit.slope), float(fit.stderr) if math.isfinite(fit.stderr) else 0.0


def drift_p_value(slope: float, standard_error: float, degrees_of_freedom: int, worse: float) -> float:
    """One-sided p-value of a slope against zero in the ``worse`` direction (+1: rising is worse,
    −1: falling is worse), from Student's t with ``degrees_of_freedom``."""
    if standard_error == 0.0:
        return 0.0 if worse * slope > 0 else 1.0
    return float(student_t.sf(worse * slope / standard_error, degrees_of_freedom))


def deadline_trend(stamps_s: Sequence[float], nominal_hz: float, edges: np.ndarray) -> dict[str, Any]:
    """Per window: achieved rate (messages / width) and late fraction (stamp intervals over
    :data:`LATE_FACTOR` / ``nominal_hz``) of a periodic publisher; their slopes and the verdict."""
    stamps = np.sort(np.asarray(stamps_s, dtype=float))
    intervals, ends = np.diff(stamps), stamps[1:]
    late_limit = LATE_FACTOR / nominal_hz
    rate, late = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        rate.append(float(np.count_nonzero((stamps >= a) & (stamps < b)) / (b - a)))
        inside = (ends >= a) & (ends < b)
        late.append(float(np.mean(intervals[inside] > late_limit)) if inside.any() else 1.0)
    return _trend(edges, {"rate_hz": rate, "late_fraction": late}, nominal_hz)


def compute_trend(stamps_s: Sequence[float], compute_ms: Sequence[float], compute_ms_max: Sequence[float],
                  cue_hz: float, edges: np.ndarray) -> dict[str, Any]:
    """Per window: median ``compute_ms`` and the fraction of diagnostics whose slowest cycle
    overran the cue period; their slopes and the verdict."""
    t = np.asarray(stamps_s, dtype=float)
    median, late = [], []
    period_ms = 1e3 / cue_hz
    for a, b in zip(edges[:-1], edges[1:]):
        inside = (t >= a) & (t < b)
        median.append(float(np.median(np.asarray(compute_ms)[inside])) if inside.any() else float("nan"))
        late.append(float(np.mean(np.asarray(compute_ms_max)[inside] > period_ms)) if inside.any() else 1.0)
    return _trend(edges, {"median_ms": median, "late_fraction": late}, None)


def _trend(edges: np.ndarray, series: dict[str, list[float]], nominal_hz: float | None) -> dict[str, Any]:
    centres = 0.5 * (edges[:-1] + edges[1:])
    span_min = float(edges[-1] - edges[0]) / 60.0 if len(edges) > 1 else 0.0
    result: dict[str, Any] = {"windows": len(centres),
                              "window_s": float(edges[1] - edges[0]) if len(edges) > 1 else 0.0,
                              "first_window_s": float(edges[0]) if len(edges) else None}
    passed = len(centres) >= 2
    limits = {"rate_hz": (-1.0, RATE_DRIFT_LIMIT * (nominal_hz or 0.0)), "late_fraction": (1.0, LATE_DRIFT_LIMIT)}
    for key, values in series.items():
        y = np.asarray(values, dtype=float)
        fit = slope_per_minute(centres, y)
        result[key] = [round(v, 6) if np.isfinite(v) else None for v in values]
        result[f"{key}_mean"] = float(np.nanmean(y)) if np.isfinite(y).any() else None
        result[f"{key}_slope_per_min"] = None if fit is None else fit[0]
        if fit is None:
            passed = False
        elif key in limits:
            worse, limit = limits[key]
            p_value = drift_p_value(*fit, int(np.isfinite(y).sum()) - 2, worse)
            result[f"{key}_slope_p"] = p_value
            passed &= not (worse * fit[0] * span_min > limit and p_value < DRIFT_SIGNIFICANCE)
    if nominal_hz is not None:
        result["nominal_hz"] = nominal_hz
    result["passed"] = bool(passed)
    return result
