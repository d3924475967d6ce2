"""Parameter checks with one-line messages that name the context and the parameter.

Contexts come from hand-written config files; a typo there should fail at load time with a
message that says which parameter of which context is wrong and what was expected, rather than
as a NaN or an exception deep inside a simulated episode. New contexts should use these too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any


def require_number(where: str, name: str, value: Any) -> float:
    """`value` as a float; rejects bools, strings and NaN, which float() would let through."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
        raise ValueError(f"{where}: {name} must be a number, got {value!r}")
    return float(value)


def require_positive(where: str, name: str, value: Any, *, allow_inf: bool = False) -> float:
    """A number > 0 (finite unless allow_inf)."""
    x = require_number(where, name, value)
    if not x > 0.0 or (math.isinf(x) and not allow_inf):
        bound = "> 0" if allow_inf else "finite and > 0"
        raise ValueError(f"{where}: {name} must be {bound}, got {value!r}")
    return x


def require_range(
    where: str,
    name: str,
    value: Any,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """A number in [lo, hi], with either end optionally open."""
    x = require_number(where, name, value)
    if (x <= lo if lo_open else x < lo) or (x >= hi if hi_open else x > hi):
        interval = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
        raise ValueError(f"{where}: {name} must be in {interval}, got {value!r}")
    return x


def require_color(where: str, name: str, value: Any) -> tuple[int, int, int]:
    """An (r, g, b) triple of integers 0-255, returned as a tuple (configs give lists)."""
    ok = (
        isinstance(value, Sequence)
        and not isinstance(value, str)
        and len(value) == 3
        and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255 for c in value)
    )
    if not ok:
        raise ValueError(f"{where}: {name} must be [r, g, b] with integers 0-255, got {value!r}")
    r, g, b = value
    return (r, g, b)
