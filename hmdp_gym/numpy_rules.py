"""numpy's elementwise rules restated for floats, so scalar code gives numpy's bits without its
per-call cost (the env's low level runs it ten times per simulated second per env); ``np_max``
and ``np_min`` are the same rules compiled, for the numba kernels."""

from __future__ import annotations

from numba import njit


def maximum(a: float, b: float) -> float:
    """``np.maximum(a, b)`` for floats: a NaN wins, and so does the second operand of a tie
    (which decides ``-0.0`` against ``0.0``)."""
    return a if a > b or a != a else b


def minimum(a: float, b: float) -> float:
    """``np.minimum(a, b)`` for floats."""
    return a if a < b or a != a else b


def clip(value: float, low: float, high: float) -> float:
    """``np.clip(value, low, high)`` for floats: the value unless it lies outside (a NaN stays)."""
    return low if value < low else high if value > high else value


np_max = njit(cache=True)(maximum)
np_min = njit(cache=True)(minimum)
