"""The check every numeric setting goes through: a finite number, in range, or an error naming it."""

from __future__ import annotations

import math


def finite_number(
    path: str, value: object, *, above: float | None = None, at_least: float | None = None, why: str = ""
) -> float:
    """``value`` as a float if it is a finite int or float (not a bool) and, when given, ``> above``
    and ``>= at_least``.

    :param path: the setting's name in the error, e.g. ``config.d_safe`` or ``costs.c2``
    :param why: the range's reason in the error (default: the bound, e.g. ``must be >= 0``)
    :raises ValueError: ``"{path}: expected a finite number, got ..."`` or ``"{path}: must be ..."``
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{path}: expected a finite number, got {value!r}")
    if above is not None and value <= above:
        raise ValueError(f"{path}: {why or f'must be > {above:g}'}, got {value!r}")
    if at_least is not None and value < at_least:
        raise ValueError(f"{path}: {why or f'must be >= {at_least:g}'}, got {value!r}")
    return float(value)
