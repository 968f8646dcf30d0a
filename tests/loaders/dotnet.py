""".NET Framework number parsing as Mission Planner (net472, MissionPlanner.csproj) runs it.

``double.Parse(s, CultureInfo.InvariantCulture)`` and ``float.Parse(...)`` use NumberStyles.Float |
NumberStyles.AllowThousands: optional white space, a leading sign, digits with ',' group separators, a '.' decimal
point and an exponent; the special values only as NumberFormatInfo.InvariantInfo spells them, compared
case-sensitively on .NET Framework ("NaN", "Infinity", "-Infinity"; .NET Core 3.0 made this case-insensitive).
A value outside the type's range throws OverflowException on .NET Framework (Single.Parse too; .NET Core 3.0 returns
infinity). Any exception is a FormatError here.
"""

from __future__ import annotations

import math
import re

import numpy as np

_FLOAT_STYLE = re.compile(r"[ \t\n\v\f\r]*[+-]?(?:\d[\d,]*(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?[ \t\n\v\f\r]*\Z")
_SPECIAL = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}
FLOAT32_MAX = float(np.finfo(np.float32).max)


class FormatError(ValueError):
    """System.FormatException / OverflowException."""


def parse_double(s: str) -> float:
    """``double.Parse(s, CultureInfo.InvariantCulture)`` on .NET Framework."""
    if s.strip() in _SPECIAL:
        return _SPECIAL[s.strip()]
    if not _FLOAT_STYLE.match(s):
        raise FormatError(f"Input string was not in a correct format: {s!r}")
    v = float(s.strip().replace(",", ""))
    if math.isinf(v):
        raise FormatError(f"Value was either too large or too small for a Double: {s!r}")
    return v


def parse_single(s: str) -> float:
    """``float.Parse(s, CultureInfo.InvariantCulture)`` on .NET Framework: a double rounded to float32, which
    overflows past float32's range."""
    v = parse_double(s)
    if math.isfinite(v) and abs(v) > FLOAT32_MAX:
        raise FormatError(f"Value was either too large or too small for a Single: {s!r}")
    return to_single(v)


def to_single(v: float) -> float:
    """C#'s ``(float)double`` cast (no exception: out of range becomes infinity)."""
    with np.errstate(over="ignore"):
        return float(np.float32(v))


def parse_int(s: str) -> int:
    """``int.Parse(s, CultureInfo.InvariantCulture)`` (NumberStyles.Integer): white space, a sign, digits."""
    if not re.fullmatch(r"\s*[+-]?\d+\s*", s):
        raise FormatError(f"Input string was not in a correct format: {s!r}")
    v = int(s)
    if not -(2**31) <= v < 2**31:
        raise FormatError(f"Value was either too large or too small for an Int32: {s!r}")
    return v
