"""numpy's elementwise ``maximum`` and ``minimum`` for scalars, as numba kernels.

The compiled env replaced numpy array code with scalar loops; these keep numpy's semantics
exactly (a NaN wins, and the second operand wins a tie), so the compiled code gives the same bits.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def np_max(a: float, b: float) -> float:
    """``np.maximum(a, b)`` for scalars: a NaN wins, and so does the second operand of a tie."""
    return a if a > b or a != a else b


@njit(cache=True)
def np_min(a: float, b: float) -> float:
    """``np.minimum(a, b)`` for scalars."""
    return a if a < b or a != a else b
