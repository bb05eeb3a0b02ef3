"""Elementary functions computed in a fixed order of IEEE-754 operations (numba, cached on disk).

The C library's ``sin``, ``cos``, ``tan``, ``atan``, ``atan2``, ``asin``, ``exp`` and ``pow`` are chosen by
the CPU at run time (glibc picks an FMA variant where the processor has FMA, and the two variants
round differently), and numpy's ufuncs dispatch to SIMD kernels per CPU. So everything an
episode's outcome depends on computes these functions here instead: argument reduction and
polynomials written with additions, multiplications and divisions only, evaluated in the order
written (numba contracts nothing into a fused multiply-add unless told to), so every machine gets
the same bits. The functions are callable from Python and from other kernels alike.

Accuracy, measured against mpmath (``tests/hmdp_gym/test_elementary.py``): within 1 ulp for
``sin``, ``cos`` and ``atan``, 1.5 ulp for ``atan2``, ``hypot`` and ``exp``, 2 ulp for ``tan``,
``asin`` and ``expm1``, 3 ulp for ``tanh``; the trigonometric functions for arguments up to
8e5 rad in magnitude (the argument reduction's range; beyond it the results are still
deterministic, but less accurate).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_OVER_PI = 0.6366197723675814
"""2/π rounded [1/rad]."""
PIO2_1 = 1.5707963267341256
"""π/2 to 33 significant bits, so that n·PIO2_1 is exact for |n| < 2^20 [rad]."""
PIO2_2 = 6.077100506303966e-11
"""The next 33 bits of π/2 [rad]."""
PIO2_3 = 2.0222662487959506e-21
"""The rest of π/2, rounded [rad]."""
REDUCTION_FREE = 0.7853981633974483
"""|x| up to π/4 needs no reduction [rad]."""

PI_HI, PI_LO = 3.141592653589793, 1.2246467991473532e-16
"""π = PI_HI + PI_LO [rad]."""
PIO2_HI, PIO2_LO = 1.5707963267948966, 6.123233995736766e-17
"""π/2 = PIO2_HI + PIO2_LO [rad]."""
PIO4_HI, PIO4_LO = 0.7853981633974483, 3.061616997868383e-17
"""π/4 = PIO4_HI + PIO4_LO [rad]."""
THREE_PIO4_HI = 2.356194490192345
"""3π/4 rounded [rad]."""
ATAN_HALF_HI, ATAN_HALF_LO = 0.4636476090008061, 2.2698777452961687e-17
"""atan(1/2) = ATAN_HALF_HI + ATAN_HALF_LO [rad]."""
ATAN_THREE_HALVES_HI, ATAN_THREE_HALVES_LO = 0.982793723247329, 1.3903311031230998e-17
"""atan(3/2) = ATAN_THREE_HALVES_HI + ATAN_THREE_HALVES_LO [rad]."""
ATAN_LARGE = float(2**66)
"""Above this |x|, atan(x) is ±π/2 to double precision."""
ATAN2_STEEP = float(2**60)
"""Above this |y/x|, atan2(y, x) is ±π/2 to double precision (below its inverse and x < 0, ±π)."""
LN2_HI = 0.6931471803691238
"""ln 2 to 32 significant bits, so that k·LN2_HI is exact for |k| < 2^21."""
LN2_LO = 1.9082149292705877e-10
"""The rest of ln 2, rounded."""
INV_LN2 = 1.4426950408889634
"""1 / ln 2 rounded."""
EXP_OVERFLOW = 709.782712893384
"""Above this x, exp(x) overflows to inf."""
EXP_UNDERFLOW = -745.1332191019412
"""Below this x, exp(x) underflows to 0."""
EXPM1_SERIES = 0.7
"""Below this |x|, expm1(x) is its Taylor series (no cancellation of exp(x) - 1)."""
TANH_ONE = 22.0
"""Above this |x|, tanh(x) is ±1 to double precision."""
HYPOT_SAFE_LOW, HYPOT_SAFE_HIGH = 1.0 / float(2**500), float(2**500)
"""Within these magnitudes x² + y² neither overflows nor underflows [m]."""


@njit(cache=True)
def _sin_polynomial(r: float, tail: float) -> float:
    """sin(r + tail) for |r| <= π/4, |tail| < ulp(r): Taylor series to r^17 (the next term is
    below 2^-62 of the result), the tail to first order."""
    z = r * r
    p = -1.0 / 6.0 + z * (
        1.0 / 120.0
        + z
        * (
            -1.0 / 5040.0
            + z
            * (
                1.0 / 362880.0
                + z
                * (
                    -1.0 / 39916800.0
                    + z * (1.0 / 6227020800.0 + z * (-1.0 / 1307674368000.0 + z * (1.0 / 355687428096000.0)))
                )
            )
        )
    )
    return r + (r * (z * p) + tail * (1.0 - 0.5 * z))


@njit(cache=True)
def _cos_polynomial(r: float, tail: float) -> float:
    """cos(r + tail) for |r| <= π/4, |tail| < ulp(r): Taylor series to r^18, the rounding of
    1 - r²/2 and the tail carried."""
    z = r * r
    p = 1.0 / 24.0 + z * (
        -1.0 / 720.0
        + z
        * (
            1.0 / 40320.0
            + z
            * (
                -1.0 / 3628800.0
                + z
                * (
                    1.0 / 479001600.0
                    + z
                    * (-1.0 / 87178291200.0 + z * (1.0 / 20922789888000.0 + z * (-1.0 / 6402373705728000.0)))
                )
            )
        )
    )
    half_z = 0.5 * z
    w = 1.0 - half_z
    return w + (((1.0 - w) - half_z) + ((z * z) * p - r * tail))


@njit(cache=True)
def _reduce(x: float) -> tuple[float, float, int]:
    """x = n·π/2 + r + tail with |r| <= π/4 (about) and |tail| < ulp(r): returns (r, tail, n mod 4).

    n·PIO2_1 and n·PIO2_2 are exact, x - n·PIO2_1 too (Sterbenz); the subtraction of n·PIO2_2
    keeps its rounding error (Knuth's two-sum), so r + tail carries about 100 bits of x - n·π/2.
    """
    if -REDUCTION_FREE <= x <= REDUCTION_FREE:
        return x, 0.0, 0
    n = np.floor(x * TWO_OVER_PI + 0.5)  # a float: no integer overflow for any x
    head, w = x - n * PIO2_1, n * PIO2_2
    r = head - w
    w_rounded = r - head
    error = (head - (r - w_rounded)) - (w + w_rounded)  # (head - w) - r exactly
    tail = error - n * PIO2_3
    reduced = r + tail
    return reduced, tail - (reduced - r), int(n - 4.0 * np.floor(0.25 * n))


@njit(cache=True)
def sin(x: float) -> float:
    """sin(x) [rad] → [-1, 1]; NaN for an infinite or NaN x."""
    if not math.isfinite(x):
        return x - x
    if x == 0.0:
        return x  # keeps the sign of zero
    r, tail, quadrant = _reduce(x)
    if quadrant == 0:
        return _sin_polynomial(r, tail)
    if quadrant == 1:
        return _cos_polynomial(r, tail)
    if quadrant == 2:
        return -_sin_polynomial(r, tail)
    return -_cos_polynomial(r, tail)


@njit(cache=True)
def cos(x: float) -> float:
    """cos(x) [rad] → [-1, 1]; NaN for an infinite or NaN x."""
    if not math.isfinite(x):
        return x - x
    r, tail, quadrant = _reduce(x)
    if quadrant == 0:
        return _cos_polynomial(r, tail)
    if quadrant == 1:
        return -_sin_polynomial(r, tail)
    if quadrant == 2:
        return -_cos_polynomial(r, tail)
    return _sin_polynomial(r, tail)


@njit(cache=True)
def tan(x: float) -> float:
    """tan(x) [rad]; NaN for an infinite or NaN x."""
    if not math.isfinite(x):
        return x - x
    if x == 0.0:
        return x  # keeps the sign of zero
    r, tail, quadrant = _reduce(x)
    if quadrant == 0 or quadrant == 2:
        return _sin_polynomial(r, tail) / _cos_polynomial(r, tail)
    return -_cos_polynomial(r, tail) / _sin_polynomial(r, tail)


@njit(cache=True)
def _atan_polynomial(u: float) -> float:
    """atan(u) - u for |u| <= 7/16: Taylor series to u^43 (the next term is below 2^-57 of atan)."""
    z = u * u
    p = 0.0
    for k in range(21, 0, -1):  # Horner, from u^43 down to u^3
        term = 1.0 / (2.0 * k + 1.0)
        p = (term if k % 2 == 0 else -term) + z * p
    return u * (z * p)


@njit(cache=True)
def atan(x: float) -> float:
    """atan(x) → [-π/2, π/2] [rad]; NaN for a NaN x."""
    if x != x or x == 0.0:
        return x  # NaN, or a zero with its sign
    t = abs(x)
    if t >= ATAN_LARGE:
        result = PIO2_HI + PIO2_LO
    elif t < 0.4375:
        return x + _atan_polynomial(x)  # keeps -0.0 and tiny x exact
    elif t < 0.6875:  # atan(t) = atan(1/2) + atan((2t - 1) / (2 + t))
        u = (2.0 * t - 1.0) / (2.0 + t)
        result = ATAN_HALF_HI + ((_atan_polynomial(u) + ATAN_HALF_LO) + u)
    elif t < 1.1875:  # atan(1) + atan((t - 1) / (t + 1))
        u = (t - 1.0) / (t + 1.0)
        result = PIO4_HI + ((_atan_polynomial(u) + PIO4_LO) + u)
    elif t < 2.4375:  # atan(3/2) + atan((t - 3/2) / (1 + 3t/2))
        u = (t - 1.5) / (1.0 + 1.5 * t)
        result = ATAN_THREE_HALVES_HI + ((_atan_polynomial(u) + ATAN_THREE_HALVES_LO) + u)
    else:  # π/2 - atan(1/t)
        u = -1.0 / t
        result = PIO2_HI + ((_atan_polynomial(u) + PIO2_LO) + u)
    return result if x > 0.0 else -result


@njit(cache=True)
def atan2(y: float, x: float) -> float:
    """The angle of the point (x, y) → [-π, π] [rad], with C's ``atan2`` rules for zeros and infinities."""
    if x != x or y != y:
        return x + y
    if y == 0.0:
        if x > 0.0 or (x == 0.0 and math.copysign(1.0, x) > 0.0):
            return y
        return math.copysign(PI_HI, y)
    if x == 0.0:
        return math.copysign(PIO2_HI, y)
    if math.isinf(x):
        if math.isinf(y):
            return math.copysign(PIO4_HI if x > 0.0 else THREE_PIO4_HI, y)
        return math.copysign(0.0, y) if x > 0.0 else math.copysign(PI_HI, y)
    if math.isinf(y):
        return math.copysign(PIO2_HI, y)
    ratio = abs(y / x)
    if ratio > ATAN2_STEEP:
        angle = PIO2_HI
    elif x < 0.0 and ratio < 1.0 / ATAN2_STEEP:
        angle = PI_HI
    else:
        angle = atan(ratio)
        if x < 0.0:
            angle = PI_HI - (angle - PI_LO)
    return math.copysign(angle, y)


@njit(cache=True)
def asin(x: float) -> float:
    """asin(x) → [-π/2, π/2] [rad] for x in [-1, 1]; NaN outside."""
    if not -1.0 <= x <= 1.0:
        return math.nan
    return atan2(x, math.sqrt((1.0 - x) * (1.0 + x)))


@njit(cache=True)
def hypot(x: float, y: float) -> float:
    """sqrt(x² + y²) without overflow or underflow [the unit of x and y]."""
    a, b = abs(x), abs(y)
    if math.isinf(a) or math.isinf(b):
        return math.inf
    if a < b:
        a, b = b, a
    if a == 0.0 or a != a or b != b:
        return a + b
    if HYPOT_SAFE_LOW < b and a < HYPOT_SAFE_HIGH:
        return math.sqrt(a * a + b * b)
    ratio = b / a
    return a * math.sqrt(1.0 + ratio * ratio)


@njit(cache=True)
def _expm1_series(r: float, terms: int) -> float:
    """exp(r) - 1 by its Taylor series to r^terms, Horner from the top."""
    p = 1.0
    for k in range(terms, 1, -1):
        p = 1.0 + p * (r / k)
    return r * p


@njit(cache=True)
def exp(x: float) -> float:
    """e^x: x = k·ln 2 + r with |r| <= ln 2 / 2, e^r by its series to r^14, scaled by 2^k."""
    if x != x:
        return x
    if x > EXP_OVERFLOW:
        return math.inf
    if x < EXP_UNDERFLOW:
        return 0.0
    k = np.floor(x * INV_LN2 + 0.5)
    r = (x - k * LN2_HI) - k * LN2_LO
    return math.ldexp(1.0 + _expm1_series(r, 14), int(k))


@njit(cache=True)
def expm1(x: float) -> float:
    """e^x - 1, accurate for small |x| too."""
    if -EXPM1_SERIES < x < EXPM1_SERIES:
        return x if x == 0.0 else _expm1_series(x, 20)
    return exp(x) - 1.0


@njit(cache=True)
def tanh(x: float) -> float:
    """tanh(x) = expm1(2|x|) / (expm1(2|x|) + 2), with the sign of x."""
    if x != x or x == 0.0:
        return x
    a = abs(x)
    if a > TANH_ONE:
        t = 1.0
    else:
        e = expm1(2.0 * a)
        t = e / (e + 2.0)
    return math.copysign(t, x)
