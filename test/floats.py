"""Helpers of the tests that compare numbers: rounding tolerances and the pacing bound on stamps."""
from __future__ import annotations

import numpy as np

ULPS = 8


def rounding(*magnitudes) -> float:
    """``ULPS`` units in the last place at the largest of ``magnitudes`` (at least 1): what rounding
    alone explains between two evaluations of one formula. numpy's SIMD loops (e.g. AVX-512 sin,
    cos, power), BLAS kernels and scalar code round differently, and which runs depends on the CPU
    and on the arrays' shapes."""
    return ULPS * float(np.finfo(float).eps) * max([1.0, *(float(np.max(np.abs(m))) for m in magnitudes)])


def most_in_a_window(times: np.ndarray, window: float) -> int:
    """The largest number of sorted ``times`` inside any window ``[t, t + window]``."""
    times = np.asarray(times)
    return int(np.max(np.searchsorted(times, times + window, side="right") - np.arange(len(times))))
