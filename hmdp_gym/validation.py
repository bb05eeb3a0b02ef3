"""The check every setting goes through: a :class:`Setting` declares a config key, :func:`check_all`
checks a dict of them, and an error names the key and the bad value, as in
``config.d_safe: must be >= 0, got -1.0``. The declarations are :mod:`hmdp_gym.settings`."""

from __future__ import annotations

import copy
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

Check = Callable[[Any, str], Any]
"""A setting's own check: ``check(value, path)`` returns the value to store or raises ValueError."""


def finite_number(
    path: str,
    value: object,
    *,
    above: float | None = None,
    at_least: float | None = None,
    below: float | None = None,
    at_most: float | None = None,
    why: str = "",
) -> float:
    """``value`` as a float if it is a finite real number (not a bool) within the bounds given:
    ``> above``, ``>= at_least``, ``< below``, ``<= at_most``.

    :param path: the setting's name in the error, e.g. ``config.d_safe`` or ``costs.c2``
    :param why: the range's reason in the error (default: the bound, e.g. ``must be >= 0``)
    :raises ValueError: ``"{path}: expected a finite number, got ..."`` or ``"{path}: must be ..."``
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{path}: expected a finite number, got {value!r}")
    broken = (
        (above is not None and value <= above and f"must be > {above:g}")
        or (at_least is not None and value < at_least and f"must be >= {at_least:g}")
        or (below is not None and value >= below and f"must be < {below:g}")
        or (at_most is not None and value > at_most and f"must be <= {at_most:g}")
    )
    if broken:
        raise ValueError(f"{path}: {why or broken}, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Setting:
    """One config key: its default, its type and range or choices, its unit, its meaning.

    ``type`` is what the value must be: ``float`` (a finite number within the bounds), ``int``
    (an integer ``>= at_least``), ``bool``, ``str`` (one of ``choices``), ``dict`` (a dict,
    then ``check``) or ``object`` (whatever ``check`` accepts; anything without one).
    ``nullable``: None is allowed too. ``why`` replaces the bound in a range error; ``values``
    describes the accepted values of a ``dict`` or ``object`` setting in the manual's table.
    """

    name: str
    default: Any
    type: type
    meaning: str
    unit: str = ""
    above: float | None = None
    at_least: float | None = None
    below: float | None = None
    at_most: float | None = None
    choices: tuple = ()
    nullable: bool = False
    why: str = ""
    values: str = ""
    check: Check | None = None

    def validate(self, value: Any, path: str, floats: bool = False) -> Any:
        """``value`` checked, as it is stored: an ``int`` setting as an int, a ``float`` one as a
        float if ``floats`` (else as given), a ``dict`` or ``object`` one as its check returns it.

        :param path: the key's name in the error, e.g. ``config.lane_width``
        :raises ValueError: ``"{path}: ..., got {value!r}"``
        """
        if value is None and self.nullable:
            return None
        if self.type is float:
            bounds = {
                "above": self.above,
                "at_least": self.at_least,
                "below": self.below,
                "at_most": self.at_most,
            }
            number = finite_number(path, value, why=self.why, **bounds)
            return number if floats else value
        if self.type is int:
            low = -math.inf if self.at_least is None else self.at_least
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
                expected = "an integer" if self.at_least is None else f"an integer >= {self.at_least}"
                raise ValueError(f"{path}: {self.why or f'expected {expected}'}, got {value!r}")
            return int(value)
        if self.type is bool:
            if not isinstance(value, bool):
                expected = "null, true or false" if self.nullable else "true or false"
                raise ValueError(f"{path}: expected {expected}, got {value!r}")
            return value
        if self.type is str:
            if value not in self.choices:
                raise ValueError(f"{path}: expected one of {list(self.choices)}, got {value!r}")
            return value
        if self.type is dict and not isinstance(value, dict):
            raise ValueError(f"{path}: expected a dict, got {value!r}")
        return value if self.check is None else self.check(value, path)

    def default_value(self) -> Any:
        """The default, a copy of its own (dict and list defaults are not shared)."""
        return copy.deepcopy(self.default)


def defaults(settings: tuple[Setting, ...]) -> dict[str, Any]:
    """Each setting's default, by name, in declaration order."""
    return {setting.name: setting.default_value() for setting in settings}


def check_all(settings: tuple[Setting, ...], values: dict, path: str, floats: bool = False) -> dict[str, Any]:
    """``values`` merged into the settings' defaults, every entry checked by its setting.

    :param path: the group's name in the errors, e.g. ``config`` or ``mpc``
    :param floats: ``float`` settings come back as floats (for compiled code)
    :raises ValueError: ``"{path}.{key}: unknown key, ..."`` or the setting's own error
    """
    known = {setting.name: setting for setting in settings}
    for key in values:
        if key not in known:
            raise ValueError(f"{path}.{key}: unknown key, expected one of {sorted(known)}")
    return {
        name: setting.validate(
            values[name] if name in values else setting.default_value(), f"{path}.{name}", floats
        )
        for name, setting in known.items()
    }


def name_list(
    value: object,
    path: str,
    every: Callable[[], list[str]],
    check: Callable[[object, str], object],
    expected: str,
) -> list[str]:
    """None (``every()``), one name or a non-empty list of names -> list of names; ``check(name,
    path)`` raises for a bad one, its path naming the entry (``path[i]`` in a list)."""
    if value is None:
        return every()
    names = [value] if isinstance(value, str) else value
    if not isinstance(names, (list, tuple)) or len(names) == 0:
        raise ValueError(f"{path}: expected {expected}, got {value!r}")
    for i, name in enumerate(names):
        check(name, path if isinstance(value, str) else f"{path}[{i}]")
    return list(names)
