"""The fixed-order elementary functions: accurate, C's special values, and compiled as written.

Accuracy is measured against mpmath at 120 bits; "compiled as written" means numba's code gives
the bits that CPython's own float arithmetic gives on the same source (``py_func``), for every
function and the kernels inside them, so nothing was reordered or fused when compiling.
"""

from __future__ import annotations

import math

import mpmath
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hmdp_gym import elementary as E

mpmath.mp.prec = 120


def ulps(got: float, exact) -> float:
    """|got - exact| in units of the last place of the correctly rounded result."""
    nearest = float(exact)
    if nearest == 0.0:
        return 0.0 if got == 0.0 else math.inf
    return float(abs(mpmath.mpf(got) - exact) / math.ulp(nearest))


def same_bits(a: float, b: float) -> bool:
    return math.copysign(1.0, a) == math.copysign(1.0, b) and (a == b or (a != a and b != b))


angles = st.one_of(
    st.floats(-10.0, 10.0),
    st.floats(-8e5, 8e5),
    st.integers(-2000, 2000).map(lambda k: k * math.pi / 4),  # near the reduction's seams
    st.floats(-1e-8, 1e-8),
)
reals = st.one_of(st.floats(-1e3, 1e3), st.floats(-1e12, 1e12), st.floats(-1e-6, 1e-6))
ACCURACY = [  # (function, mpmath's, inputs, bound [ulp])
    (E.sin, mpmath.sin, angles, 1.0),
    (E.cos, mpmath.cos, angles, 1.0),
    (E.tan, mpmath.tan, angles, 2.0),
    (E.atan, mpmath.atan, reals, 1.0),
    (E.asin, mpmath.asin, st.floats(-1.0, 1.0), 2.0),
    (E.exp, mpmath.exp, st.one_of(st.floats(-745.0, 709.0), st.floats(-2.0, 2.0)), 1.5),
    (E.expm1, mpmath.expm1, st.one_of(st.floats(-40.0, 40.0), st.floats(-1e-6, 1e-6)), 2.0),
    (E.tanh, mpmath.tanh, st.one_of(st.floats(-30.0, 30.0), st.floats(-0.5, 0.5)), 3.0),
]


@pytest.mark.parametrize(
    ("function", "exact", "inputs", "bound"), ACCURACY, ids=lambda v: getattr(v, "__name__", "")
)
def test_accuracy_against_mpmath(function, exact, inputs, bound):
    @settings(max_examples=400, deadline=None)
    @given(inputs)
    def check(x):
        assert ulps(function(x), exact(mpmath.mpf(x))) <= bound, x

    check()


@settings(max_examples=400, deadline=None)
@given(reals, reals)
def test_atan2_and_hypot_against_mpmath(y, x):
    if y != 0.0:  # mpmath has no signed zero: the special values are tested apart
        assert ulps(E.atan2(y, x), mpmath.atan2(mpmath.mpf(y), mpmath.mpf(x))) <= 1.5
    assert ulps(E.hypot(x, y), mpmath.sqrt(mpmath.mpf(x) ** 2 + mpmath.mpf(y) ** 2)) <= 1.5


SPECIAL = [0.0, -0.0, math.inf, -math.inf, math.nan, 1.0, -1.0, 5e-324, -5e-324]


@pytest.mark.parametrize("y", SPECIAL)
@pytest.mark.parametrize("x", SPECIAL)
def test_atan2_follows_c_on_special_values(y, x):
    assert same_bits(E.atan2(y, x), math.atan2(y, x))


@pytest.mark.parametrize("x", [0.0, -0.0, 5e-324, -1e-300])
def test_odd_functions_keep_zeros_and_tiny_arguments(x):
    for function in (E.sin, E.tan, E.atan, E.asin, E.expm1, E.tanh):
        assert same_bits(function(x), x)
    assert E.cos(x) == 1.0 and E.exp(x) == 1.0


def test_exp_overflows_and_underflows_as_c_does():
    assert E.exp(710.0) == math.inf and E.exp(-746.0) == 0.0 and E.exp(-math.inf) == 0.0
    assert E.exp(-740.0) == math.exp(-740.0)  # a subnormal result
    assert E.tanh(math.inf) == 1.0 and E.tanh(-math.inf) == -1.0 and E.expm1(-math.inf) == -1.0


@pytest.mark.parametrize("x", [math.inf, -math.inf, math.nan])
def test_non_finite_arguments(x):
    assert all(math.isnan(f(x)) for f in (E.sin, E.cos, E.tan))
    assert E.hypot(x, 1.0) == math.inf if math.isinf(x) else math.isnan(E.hypot(x, 1.0))
    assert E.atan(x) == math.copysign(E.PIO2_HI, x) if math.isinf(x) else math.isnan(E.atan(x))


def test_asin_outside_its_domain_is_nan():
    assert math.isnan(E.asin(1.5)) and math.isnan(E.asin(-1.0000000000000002))


COMPILED = [E._atan_polynomial, E.sin, E.cos, E.tan, E.atan, E.asin, E.exp, E.expm1, E.tanh]


@pytest.mark.parametrize("function", COMPILED, ids=lambda f: f.__name__)
def test_compiled_as_written(function):
    @settings(max_examples=300, deadline=None)
    @given(st.one_of(st.floats(-1.0, 1.0), st.floats(-1e4, 1e4)))
    def check(x):
        assert same_bits(function(x), function.py_func(x)), x

    check()


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4))
def test_two_argument_functions_and_the_reduction_compiled_as_written(a, b):
    assert same_bits(E.atan2(a, b), E.atan2.py_func(a, b))
    assert same_bits(E.hypot(a, b), E.hypot.py_func(a, b))
    reduced, reduced_py = E._reduce(a), E._reduce.py_func(a)
    assert all(same_bits(got, want) for got, want in zip(reduced, reduced_py, strict=True))
    r, tail = math.remainder(a, 1.0) * E.REDUCTION_FREE, b * 1e-21
    for kernel in (E._sin_polynomial, E._cos_polynomial):
        assert same_bits(kernel(r, tail), kernel.py_func(r, tail))
