"""The allowed range of every configurable number, carried in the config dataclasses' type hints.

A field reads `time_constant_s: Positive = 0.08`: `Positive` is `Annotated[float, Bounds(...)]`, so the type
checker still sees a float and the scenario loader (app/run/scenario.py) reads the range and refuses a value
outside it, with the file, the dotted field and the range in one line. A float with no bound of its own must
still be finite and within +-1e6: no NaN, inf or huge value reaches a cell.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Annotated


@dataclass(frozen=True)
class Bounds:
    """A closed range [low, high], open at the low end when `low_open` (0 excluded for a positive value)."""

    low: float
    high: float
    low_open: bool = False
    inf_means_none: bool = False  # +inf is admitted and means "none given" (a force limit the user did not set)

    def admits(self, value: float) -> bool:
        """Whether the value is finite and within the range (or +inf, where that means none given)."""
        if self.inf_means_none and value == math.inf:
            return True
        if not math.isfinite(value) or value > self.high:
            return False
        return value > self.low if self.low_open else value >= self.low

    def text(self) -> str:
        """The range as a reader writes it: 'a value in (0, 10000]'."""
        none = " or .inf for none" if self.inf_means_none else ""
        return f"a value in {'(' if self.low_open else '['}{_number(self.low)}, {_number(self.high)}]{none}"


@dataclass(frozen=True)
class SafeName:
    """A string usable as one file name: letters, digits, '.', '_' and '-', not starting with '.'."""

    max_len: int = 64
    pattern: re.Pattern = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")

    def admits(self, value: str) -> bool:
        return len(value) <= self.max_len and self.pattern.fullmatch(value) is not None

    def text(self) -> str:
        return f"a name of letters, digits, '.', '_', '-', at most {self.max_len} characters"


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e12 else f"{x:g}"


ANY_FLOAT = Bounds(-1e6, 1e6)  # every float without its own bound

Finite = Annotated[float, ANY_FLOAT]  # any finite value within +-1e6 (a bias, a signed offset)
Positive = Annotated[float, Bounds(0.0, 1e6, low_open=True)]  # a gain, a rate, a limit: more than 0
NonNegative = Annotated[float, Bounds(0.0, 1e6)]  # a noise, a threshold, a margin: 0 or more
Fraction = Annotated[float, Bounds(0.0, 1.0)]  # a share of something, 0 to 1
PositiveFraction = Annotated[float, Bounds(0.0, 1.0, low_open=True)]  # a share, more than 0
Seconds = Annotated[float, Bounds(0.0, 3600.0, low_open=True)]  # a duration or time constant (s), more than 0
SecondsOrZero = Annotated[float, Bounds(0.0, 3600.0)]  # a delay or settle time (s), 0 or more
Hertz = Annotated[float, Bounds(0.1, 10_000.0)]  # a rate (1/s)
Workspace = Annotated[float, Bounds(-2.0, 2.0)]  # a coordinate in the cell (m)
Length = Annotated[float, Bounds(0.0, 2.0, low_open=True)]  # a height, a distance, a tolerance (m), more than 0
LengthOrZero = Annotated[float, Bounds(0.0, 2.0)]  # an offset or margin (m), 0 or more
Angle = Annotated[float, Bounds(-2 * math.pi, 2 * math.pi)]  # an angle (rad)
Force = Annotated[float, Bounds(0.0, 10_000.0, low_open=True)]  # a force or force limit (N), more than 0
ForceLimit = Annotated[float, Bounds(0.0, 10_000.0, low_open=True, inf_means_none=True)]  # a force limit (N), or
# .inf where the user gives none
Mass = Annotated[float, Bounds(0.0, 1_000.0, low_open=True)]  # a mass (kg), more than 0
Scale = Annotated[float, Bounds(0.05, 20.0)]  # a geometric scale factor
Pixels = Annotated[int, Bounds(16, 1024)]  # an image side (px)
Count = Annotated[int, Bounds(0, 1_000_000)]  # a number of things, 0 or more
Seed = Annotated[int, Bounds(0, 2**32 - 1)]  # a random seed (numpy's range)
FileName = Annotated[str, SafeName()]  # a name that ends up in a file name
