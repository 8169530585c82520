"""Per-channel normalisation to zero mean and unit std, fitted on the training rows only (so that
held-out objects do not leak into the model) and stored in the checkpoint so that a checkpoint alone
can answer queries."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from affcli.data.tuples import Rollouts

# Physical floor of a std (m, rad, N, or m of depth): a joint that never moves in the data would
# otherwise blow its normalised noise up to 1e6.
STD_FLOOR = 1e-3


def duration_key(channel: str) -> str:
    """The normaliser's entry for a trajectory channel's log-duration (stores with durations)."""
    return f"duration/{channel}"


@dataclass
class Normalizer:
    mean: dict[str, np.ndarray]  # channel -> (d,) ((1,) for object depth)
    std: dict[str, np.ndarray]

    @classmethod
    def fit(cls, ro: Rollouts, rows: np.ndarray) -> Normalizer:
        mean, std = {}, {}

        def put(name: str, x: np.ndarray) -> None:  # x: (n, d)
            mean[name] = x.mean(axis=0).astype(np.float32)
            std[name] = np.maximum(x.std(axis=0), STD_FLOOR).astype(np.float32)

        # durations in log seconds: they are positive and vary by factors
        log_d = None if ro.duration is None else np.log(ro.duration)
        put("object", ro.depth[rows].reshape(-1, 1))
        put("effect", ro.effect[rows].reshape(-1, ro.effect.shape[-1]))
        if log_d is not None:
            put(duration_key("effect"), log_d[rows, None])
        for code, a in enumerate(ro.agents):
            own = rows[ro.agent[rows] == code]
            if own.size:
                put(a, ro.joints[a][own].reshape(-1, ro.joints[a].shape[-1]))
                if log_d is not None:
                    put(duration_key(a), log_d[own, None])
        return cls(mean, std)

    def norm(self, channel: str, x: np.ndarray) -> np.ndarray:
        """Physical -> normalised; the last axis is the channel's dims (scalar depth broadcasts)."""
        return ((x - self.mean[channel]) / self.std[channel]).astype(np.float32)

    def denorm(self, channel: str, x: np.ndarray) -> np.ndarray:
        return (x * self.std[channel] + self.mean[channel]).astype(np.float32)

    def denorm_std(self, channel: str, s: np.ndarray) -> np.ndarray:
        return (s * self.std[channel]).astype(np.float32)

    def seconds(self, channel: str, x: np.ndarray) -> np.ndarray:
        """Normalised log-durations (n,) of a trajectory channel -> seconds (n,)."""
        log_d = self.denorm(duration_key(channel), np.asarray(x, np.float32)[:, None])[:, 0]
        return np.exp(log_d.astype(np.float64))

    def to_json(self) -> dict:
        return {c: {"mean": self.mean[c].tolist(), "std": self.std[c].tolist()} for c in self.mean}

    @classmethod
    def from_json(cls, obj: dict) -> Normalizer:
        return cls({c: np.asarray(v["mean"], np.float32) for c, v in obj.items()},
                   {c: np.asarray(v["std"], np.float32) for c, v in obj.items()})
