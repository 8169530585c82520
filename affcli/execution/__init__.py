"""Executing generated actions for every scenario and agent (`affcli execute`): the paper's central
claim, one robot's action generated from another robot's action or from an effect, judged by what
happens when the robot runs it rather than by its distance to a recording.

For each held-out rollout of the store (the source), the model is given the rollout's object image
and effect, its effect alone, or its object image and another agent's action, and generates the
target agent's action. The scenario's own `execute` rebuilds the source rollout's start state from
its seed, plays the action (guarded like the scripted motion) and measures the outcome as a
collected rollout is measured. Success: the outcome the target agent's own recordings have for that
object (a Baxter generated to lift a box too wide for its hand should fail, as its recordings do).

    config    ExecuteConfig and `validate`
    queries   the source rollouts, what is given, what is expected
    simulate  the playback in PyBullet and its measurement
    summary   the table per object and expected outcome; execution.md / .json

`execute(ExecuteConfig)` runs one command (the library form of `affcli execute`). Any model kind
serves: ours, a concatenation baseline, or nearest-neighbour retrieval (`affcli train --model knn`).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from affcli.errors import InputError
from affcli.execution.config import EFFECT_SOURCES, ExecuteConfig, validate
from affcli.execution.queries import Query, build_queries, expected_outcome, source_rows
from affcli.execution.simulate import Executed, execute_queries, nearest_action
from affcli.execution.summary import Outcome, markdown, write_outputs
from affcli.model.ensemble import model_label

__all__ = ["EFFECT_SOURCES", "ExecuteConfig", "Executed", "Outcome", "Query", "build_queries", "execute", "expected_outcome",
           "markdown", "nearest_action", "source_rows", "validate", "write_outputs"]


def _feasibility_thresholds(predictor) -> dict[str, float]:
    """The checkpoint's feasibility thresholds, or, for a run saved before checkpoints stored them,
    the same ones computed now on its training tuples (evaluation/evaluator.py)."""
    if predictor.record.feasibility:
        return dict(predictor.record.feasibility)
    from affcli.evaluation.evaluator import feasibility_thresholds
    from affcli.evaluation.loading import load_for_eval

    s = load_for_eval(predictor.path)
    return feasibility_thresholds(s.model, s.evaluator, s.device)


def execute(ec: ExecuteConfig, progress=None) -> Outcome:
    """Run one execution command; raises AffcliError on bad input. `progress(done, total)` after each
    executed query."""
    t0 = time.perf_counter()
    validate(ec)
    import torch

    from affcli import query
    from affcli.data.store import DatasetStore
    from affcli.data.tuples import load_rollouts

    torch.manual_seed(ec.seed)
    predictor = query.load(ec.checkpoint)
    rec = predictor.record
    agents = [a for a, _ in predictor.channels.agents]
    if ec.agent not in agents:
        raise InputError(f"--agent {ec.agent!r} is not an agent of this model ({', '.join(agents)})")
    if ec.source not in EFFECT_SOURCES and ec.source not in agents:
        raise InputError(f"--from {ec.source!r}: give effect, object+effect or another agent of this model ({', '.join(agents)})")
    dataset = Path(ec.dataset) if ec.dataset is not None else Path(rec.dataset.path)
    ro = load_rollouts(dataset)
    if ro.manifest["scenario"] != rec.scenario:
        raise InputError(f"dataset {dataset} is a {ro.manifest['scenario']} store; the model was trained on {rec.scenario}")
    missing = [a for a in {ec.agent, *([] if ec.source in EFFECT_SOURCES else [ec.source])} if a not in ro.agents]
    if missing:
        raise InputError(f"dataset {dataset} has no rollouts of {missing} (its agents: {', '.join(ro.agents)})")
    seeds = DatasetStore.open(dataset).read("seed")
    # a run trained on an object subset of this very store never saw the other objects either
    same_store = Path(rec.dataset.path).resolve() == dataset.resolve()
    trained = rec.dataset.objects if same_store else None
    queries = build_queries(ro, seeds, ec, trained)
    preds = predictor.predict_many([q.given for q in queries], want=[ec.agent])
    res = [p[ec.agent] for p in preds]
    actions = [r.mean for r in res]
    durations = [r.duration for r in res]  # s, a timed model's prediction; None: the scenario's own
    picked: list[int | None] = [None] * len(res)
    if ec.pick:  # an ambiguous answer becomes one picked alternative (affcli/pick.py)
        from affcli.pick import candidates, pick

        rows = candidates(ro, ec.agent, trained)
        for k, r in enumerate(res):
            if r.ambiguous:
                chosen = pick(predictor, queries[k].given, ec.agent, ro, rows, ec.obs)
                actions[k], durations[k], picked[k] = chosen.result.mean, chosen.result.duration, chosen.row
    stds = [r.mean_std_norm if predictor.model.has_std else None for r in res]
    feasible = [None] * len(res)
    if "object" in ec.given:  # beforehand: does the model predict the agent can cause the effect at all?
        feasible = [f.feasible for f in predictor.feasibility_many([q.given for q in queries], ec.agent, actions,
                                                                  _feasibility_thresholds(predictor))]
    results = execute_queries(ro, queries, actions, ec.agent, stds, [r.ambiguous for r in res],
                              np.asarray(rec.norm.std[ec.agent]), picked, feasible, progress, durations)
    given = {"effect": "the effect", "object+effect": "the object image + the effect"}.get(ec.source, f"the object image + {ec.source}'s action")
    if ec.pick:
        given += " (--pick: an action flagged ambiguous replaced by one picked alternative)"
    out = Outcome(str(predictor.path), model_label(rec.label, predictor.model), rec.scenario, str(dataset), ec.agent, given,
                  ro.manifest["effect"].get("units", ""), results)
    out.wall_s = time.perf_counter() - t0
    if ec.out is not None:
        out.written = write_outputs(Path(ec.out), out)
    return out
