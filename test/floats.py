"""The absolute tolerance of two floating-point evaluations of one quantity."""
from __future__ import annotations

import numpy as np

ULPS = 8


def rounding(*magnitudes) -> float:
    """``ULPS`` units in the last place at the largest of ``magnitudes`` (at least 1): what rounding
    alone explains between two evaluations of one formula. numpy's SIMD loops (e.g. AVX-512 sin,
    cos, power), BLAS kernels and scalar code round differently, and which runs depends on the CPU
    and on the arrays' shapes."""
    return ULPS * float(np.finfo(float).eps) * max([1.0, *(float(np.max(np.abs(m))) for m in magnitudes)])
