"""Physical disturbances of the held object: a pull that makes it slip in the grip (for slip detection's tests).

Unlike faults (sim_cell/faults.py), which act on observations only, a disturbance acts on the world: a
downward pull on the object once it has been lifted, for a short time, as a snag or a knock would.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_cell.bounds import Force, LengthOrZero, Seconds


@dataclass(frozen=True)
class PullConfig:
    """A pull straight down on the object, once, after it has been lifted."""

    force_n: Force = 15.0  # the pull (N)
    duration_s: Seconds = 0.08  # how long it lasts (s)
    after_lift_m: LengthOrZero = 0.05  # it starts once the object is this far above where it lay (m)

    def __post_init__(self) -> None:
        if not (self.force_n > 0 and self.duration_s > 0 and self.after_lift_m >= 0):
            raise ValueError(f"a pull needs a positive force and duration, got {self.force_n} N for {self.duration_s} s")
