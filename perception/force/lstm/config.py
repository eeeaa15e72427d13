"""The image-sequence LSTM's architecture (seed 002, Table 2), free of torch so that the runtime can rebuild it.

`perception.force.lstm.model` builds the torch network from an `LSTMConfig`; `perception.force.lstm.runtime`
checks a weight file against one. The config travels inside the weight file as JSON (`to_dict`, `from_dict`).
"""

from __future__ import annotations

import enum
from dataclasses import asdict, dataclass, field

from perception.force.lstm.preprocess import LSTMPreprocess

__all__ = ["PRESETS", "LSTMConfig", "Pooling", "preset"]


class Pooling(enum.Enum):
    """How the last LSTM's outputs over a window become the FC head's input."""

    MEAN = "mean"  # the seed's late fusion: the element-wise mean over the steps (every frame weighs the same)
    LAST = "last"  # the last step's output alone (the window's past reaches it through the recurrence)


@dataclass(frozen=True)
class LSTMConfig:
    """Sizes of the stacked LSTMs and the FC head; the defaults are the seed's (Table 2).

    Output scale: the network's linear output is force / force_scale_n; the runtime multiplies it back, so every
    estimate it gives is in N. The seed's forces are a few N and its MSEs are in N^2, so the default scale is 1 N.
    """

    steps: int = 40  # frames per window (the seed's 40 time steps); 1 makes the same-size single-frame network
    hidden: tuple[int, ...] = (10, 5)  # units of each stacked LSTM, first to last (the seed's 10 then 5)
    fc: tuple[int, ...] = (10, 10)  # units of each FC layer after the mean over steps, each followed by an ELU
    elu_alpha: float = 1.0  # the ELUs' alpha (the seed's 1.0)
    keep_prob: float = 0.9  # dropout keep probability between consecutive FC layers in training (the seed's 0.9)
    force_scale_n: float = 1.0  # the network predicts force / force_scale_n (N); estimates are scaled back to N
    tf_init: bool = True  # initialise as TensorFlow's LSTM cell and dense layers do (the seed's framework: Glorot-uniform
    # input and dense weights, orthogonal recurrent weights, zero biases but the forget gate's 1); torch's own uniform
    # +-1/sqrt(units) saturates the gates on 400 inputs: 30 epochs on the sponge gave a test MSE of 0.083 N^2, against
    # 0.053 with this (one split of 8/2/4 sets, 2026-12-21)
    pooling: Pooling = Pooling.MEAN  # the steps' outputs to the head: the seed's mean; a mean over a causal window
    # trails the force by about half the window on every edge (reports/lstm/traces.png), which LAST does not
    preprocess: LSTMPreprocess = field(default_factory=LSTMPreprocess)  # frame -> input vector

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise ValueError(f"steps {self.steps} must be at least 1")
        if not self.hidden or not self.fc or min(self.hidden + self.fc) < 1:
            raise ValueError(f"hidden {self.hidden} and fc {self.fc} need at least one layer each, all of >= 1 unit")
        if not 0.0 < self.keep_prob <= 1.0:
            raise ValueError(f"keep_prob {self.keep_prob} is not in (0, 1]")
        if self.force_scale_n <= 0.0:
            raise ValueError(f"force_scale_n {self.force_scale_n} must be positive (N)")

    @property
    def inputs(self) -> int:
        """Length of one time step's input vector (the prepared frame: side_px**2, the seed's 400)."""
        return self.preprocess.features

    def to_dict(self) -> dict:
        """A JSON-ready dict of the config (tuples become lists, the pooling its name)."""
        return asdict(self) | {"pooling": self.pooling.value}

    @staticmethod
    def from_dict(data: dict) -> LSTMConfig:
        """The config `to_dict` wrote; TypeError or ValueError if a field is missing, unknown or of the wrong kind."""
        fields = dict(data)
        pre = LSTMPreprocess(**fields.pop("preprocess"))
        fields["pooling"] = Pooling(fields.get("pooling", Pooling.MEAN.value))  # files before the field pooled by mean
        for key in ("hidden", "fc"):
            fields[key] = tuple(int(n) for n in fields[key])
        return LSTMConfig(**fields, preprocess=pre)


PRESETS: dict[str, LSTMConfig] = {
    "seed": LSTMConfig(),  # Table 2: 40 steps, LSTM 10 -> LSTM 5 -> mean -> FC 10 ELU -> dropout -> FC 10 ELU -> 1
    "single-frame": LSTMConfig(steps=1),  # the same network fed one frame: the comparison of the same size
    "last-step": LSTMConfig(pooling=Pooling.LAST),  # the seed's network with the last step's output in place of the mean
    # the `lstm` force source's, on the loop's wrist camera: last-step on the whole frame at 32 x 32 (the seed's centre
    # half at 20 x 20 cut off the bed's pins pushed up through its housing and left 3 px per pin)
    "wrist": LSTMConfig(pooling=Pooling.LAST, preprocess=LSTMPreprocess(crop_fraction=1.0, side_px=32)),
}


def preset(name: str) -> LSTMConfig:
    """A named architecture; ValueError names the known ones."""
    if name not in PRESETS:
        raise ValueError(f"unknown LSTM preset {name!r} (known: {', '.join(PRESETS)})")
    return PRESETS[name]
