"""Number types of the scenario schema: each carries its rule, stated in its message.

``Positive`` is a finite number > 0, ``OpenUnit`` one in (0, 1), and so on; a boolean
or a string is not a number (TOML's ``"0.3"`` is refused, not read as 0.3). The rule
reads the same wherever the type is used, in pydantic's words for the rest of the
schema ("Input should be less than 1"), with the whole range where there are two bounds
(``"Input should be less than 1; allowed range is (0, 1)"``).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import AfterValidator, BeforeValidator


def _number(value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError("Input should be a valid number")
    if not math.isfinite(value):
        raise ValueError("Input should be a finite number")
    return float(value)


def _string(value):
    if not isinstance(value, str):
        raise ValueError("Input should be a valid string")
    return value


def _boolean(value):
    if not isinstance(value, bool):
        raise ValueError("Input should be a valid boolean (true or false)")
    return value


def _integer(value):
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ValueError("Input should be a valid integer")
    return value


def _range(gt=None, ge=None, lt=None, le=None, unit: str = "") -> str:
    """``"; allowed range is (0, 1)"`` for two bounds, else ``""``."""
    low, high = (gt if gt is not None else ge), (lt if lt is not None else le)
    if low is None or high is None:
        return ""
    return (f"; allowed range is {'(' if gt is not None else '['}{low:g}, {high:g}"
            f"{')' if lt is not None else ']'}{' ' + unit if unit else ''}")


def bounded(*, gt=None, ge=None, lt=None, le=None, unit: str = "", integer: bool = False):
    """A number type within the given bounds (``integer``: a whole number)."""
    u = f" {unit}" if unit else ""
    whole = _range(gt, ge, lt, le, unit)
    tests = [(gt, lambda v, b: v > b, "greater than"), (ge, lambda v, b: v >= b, "greater than or equal to"),
             (lt, lambda v, b: v < b, "less than"), (le, lambda v, b: v <= b, "less than or equal to")]
    tests = [(b, ok, f"Input should be {words} {b:g}{u}{whole}") for b, ok, words in tests if b is not None]

    def check(v):
        for bound, ok, rule in tests:
            if not ok(v, bound):
                raise ValueError(rule)
        return v

    base = int if integer else float
    return Annotated[base, BeforeValidator(_integer if integer else _number), AfterValidator(check)]


def choice(*values: str):
    """One of the strings ``values`` (a closed set); a non-string is refused as such."""
    return Annotated[Literal[values], BeforeValidator(_string)]


#: a finite number
Number = Annotated[float, BeforeValidator(_number)]
#: true or false (not 1, "yes" or "true")
Flag = Annotated[bool, BeforeValidator(_boolean)]
#: > 0
Positive = bounded(gt=0.0)
#: >= 0
NonNegative = bounded(ge=0.0)
#: in (0, 1)
OpenUnit = bounded(gt=0.0, lt=1.0)
#: in [0, 1)
UnitDamping = bounded(ge=0.0, lt=1.0)
#: a whole number >= 1
Count = bounded(ge=1, integer=True)
#: in (0, 1]
UnitFraction = bounded(gt=0.0, le=1.0)


#: the word that asks for a quantity chosen by erodem (``dem.timestep = "auto"``)
AUTO = "auto"


def _step_or_auto(value):
    if isinstance(value, str):
        if value != AUTO:
            raise ValueError(f'Input should be a time step > 0 s or "{AUTO}"')
        return value
    value = _number(value)
    if not value > 0.0:
        raise ValueError(f'Input should be greater than 0 s (a time step) or "{AUTO}"')
    return value


#: a time step [s] > 0, or "auto"
StepOrAuto = Annotated[float | Literal["auto"], BeforeValidator(_step_or_auto)]
