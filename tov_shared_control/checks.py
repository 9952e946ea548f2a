"""Validation of settings: a ``ValueError`` whose message starts with the parameter's name."""
from __future__ import annotations

from typing import Sequence

import numpy as np

ROTATION_TOLERANCE = 1e-6


def positive(name: str, value: float | Sequence[float], size: int = 1) -> np.ndarray:
    """``value`` as ``size`` finite numbers > 0 (a scalar is repeated)."""
    array = np.asarray(value, dtype=float).reshape(-1)
    if array.size == 1 and size > 1:
        array = np.full(size, array[0])
    if array.size != size:
        raise ValueError(f"{name}: expected {size} value(s), got {array.size}")
    if not np.all(np.isfinite(array)) or np.any(array <= 0.0):
        raise ValueError(f"{name}: must be positive and finite, got {array.tolist()}")
    return array


def non_negative(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value < 0.0:
        raise ValueError(f"{name}: must be non-negative and finite, got {value}")
    return value


def is_rotation(matrix: np.ndarray, tolerance: float = ROTATION_TOLERANCE) -> bool:
    """``matrix`` is a finite 3x3 proper rotation (``RᵀR = I``, ``det R = 1``) within ``tolerance``."""
    matrix = np.asarray(matrix, dtype=float)
    if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
        return False
    with np.errstate(over="ignore", invalid="ignore"):  # huge entries: the test below fails
        return (float(np.max(np.abs(matrix.T @ matrix - np.eye(3)))) <= tolerance
                and float(np.linalg.det(matrix)) > 0.0)
