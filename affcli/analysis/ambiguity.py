"""Ambiguity of an agent channel (the paper's roll UR10 discussion): two pushes of one robot can cause
the same effect, so without that robot's own action among the inputs its channel has two answers and
the model's predicted std shows it."""

from __future__ import annotations

import numpy as np
import torch

from affcli.evaluation.evaluator import predict_batch
from affcli.evaluation.tables import EvalTarget


@torch.no_grad()
def ambiguity(target: EvalTarget, agent: str = "ur10") -> list[dict]:
    """Mean predicted std of an agent channel with and without that agent among the inputs."""
    s, ev = target.session, target.evaluator
    names = s.model.names
    others = [n for n in names if n != agent]
    thr = s.record.ambiguity.get(agent)
    rows = []
    for given in (others, names, ["object"], ["object", agent]):
        batch = target.batch(given)
        std = predict_batch(s.model, batch.to(s.device))[agent][1].cpu().numpy()  # (B, T, d) normalised
        has = batch.present[:, names.index(agent)].bool().numpy()
        per = std[has].reshape(has.sum(), -1).mean(axis=1)
        rad = ev.norm.denorm_std(agent, std[has]).mean()
        rows.append({"given": "+".join(given), "std_rad": float(rad), "std_normalised": float(per.mean()),
                     "flagged": float(np.mean(per > thr)) if thr is not None else float("nan"), "n": int(has.sum())})
    return rows
