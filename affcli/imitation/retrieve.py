"""The retrieval baseline of imitation: instead of generating an action, replay the recorded action
of the training rollout that looks most like the demo, the same object with the nearest final
displacement. No model is involved; it is what the learnt model must beat (docs/imitation.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from affcli.errors import InputError
from affcli.imitation.demos import Demo
from affcli.imitation.generate import AGENT, Clip, Generated, playback_duration
from affcli.model.config import Channels


def retrieve(store: Path, demos: list[Demo], cfg: dict) -> list[Generated]:
    """For each demo, the recorded xArm 7 action (the store's action channel) of the training rollout
    of `store` of the same object whose final displacement (x, y) is nearest the demo's, as a
    `Generated` with zero std, played over the rollout's recorded duration (read from the trajectory,
    playback_duration, for a store recorded without durations); `cfg` is the demo store's move config.
    InputError when the store is no move robot store, or has no training rollout of a demo's object."""
    from affcli.data.tuples import load_rollouts

    ro = load_rollouts(store)
    if ro.manifest.get("scenario") != "move" or AGENT not in ro.agents:
        raise InputError(f"--nearest-rollout {store} is not a move robot store (it has agents {ro.agents})")
    names = np.array([o["name"] for o in ro.manifest["objects"]])[ro.object]  # (N,)
    train = ro.train_mask() & (ro.agent == ro.agents.index(AGENT))
    final = ro.effect[:, -1, :2]  # (N, 2)
    measured = Channels.from_manifest(ro.manifest).action_channel == "measured"
    out = []
    for d in demos:
        rows = np.flatnonzero(train & (names == d.object))
        if not rows.size:
            raise InputError(f"--nearest-rollout {store} has no training rollout of {d.object!r}")
        best = rows[np.argmin(np.linalg.norm(final[rows] - d.effect[-1, :2], axis=1))]
        q = ro.joints[AGENT][best].astype(float)
        seconds = float(ro.duration[best]) if ro.duration is not None else playback_duration(q, cfg)
        out.append(Generated(q, np.zeros_like(q), q, Clip(), seconds, 0.0, 0.0, None, False, measured))
    return out
