"""Ambiguity of an agent channel (the paper's roll UR10 discussion): two pushes of one robot can cause
the same effect, so without that robot's own action among the inputs its channel has two answers and
the model's predicted std shows it."""

from __future__ import annotations

import numpy as np
import torch

from affcli.evaluation.evaluator import predict_batch
from affcli.evaluation.tables import EvalTarget


def auroc(positive: np.ndarray, negative: np.ndarray) -> float:
    """Area under the ROC curve of a score that should be higher for `positive` than for `negative`:
    the probability that a random positive scores above a random negative (ties count half)."""
    pos, neg = np.asarray(positive, float)[:, None], np.asarray(negative, float)[None, :]
    return float(((pos > neg).sum() + 0.5 * (pos == neg).sum()) / (pos.size * neg.size))


@torch.no_grad()
def ambiguity(target: EvalTarget, agent: str = "ur10") -> tuple[list[dict], float]:
    """Mean predicted std of an agent channel with and without that agent among the inputs, and the
    flag's quality as a detector: the AUROC of the per-tuple mean std for telling the queries without
    the agent's own input (ambiguous: two pushes fit) from those with it."""
    s, ev = target.session, target.evaluator
    names = s.model.names
    others = [n for n in names if n != agent]
    thr = s.record.ambiguity.get(agent)
    rows, scores = [], {True: [], False: []}
    for given in (others, names, ["object"], ["object", agent]):
        batch = target.batch(given)
        std = predict_batch(s.model, batch.to(s.device))[agent][1].cpu().numpy()  # (B, T, d) normalised
        has = batch.present[:, names.index(agent)].bool().numpy()
        per = std[has].reshape(has.sum(), -1).mean(axis=1)
        rad = ev.norm.denorm_std(agent, std[has]).mean()
        rows.append({"given": "+".join(given), "std_rad": float(rad), "std_normalised": float(per.mean()),
                     "flagged": float(np.mean(per > thr)) if thr is not None else float("nan"), "n": int(has.sum())})
        scores[agent not in given].append(per)
    return rows, auroc(np.concatenate(scores[True]), np.concatenate(scores[False]))
