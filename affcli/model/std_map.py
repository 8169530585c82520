"""The recalibration of a channel's predicted std (fitted by affcli/evaluation/calibration.py, stored
in a run record, applied by `affcli query`): a plain monotone map of the normalised std, kept here,
below both, so that query and evaluation read the same definition."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class StdMap:
    """The recalibration of one channel's normalised std s: factor * ref * (s / ref) ** power."""

    factor: float = 1.0
    power: float = 1.0
    ref: float = 1.0  # the channel's median normalised std on the rows it was fitted on

    def apply(self, std_norm):
        """The recalibrated normalised std (numpy array or torch tensor, any shape)."""
        return self.factor * self.ref * (std_norm / self.ref) ** self.power

    def to_json(self) -> dict:
        return {"factor": self.factor, "power": self.power, "ref": self.ref}

    @classmethod
    def from_json(cls, obj: dict) -> StdMap:
        return cls(float(obj["factor"]), float(obj["power"]), float(obj["ref"]))


IDENTITY = StdMap()
