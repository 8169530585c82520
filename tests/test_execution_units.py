"""`affcli execute`'s bookkeeping without physics: which outcome a target agent's executed action
should have, which rows are queries, which recorded actions a pick chooses from."""

import numpy as np
import pytest

from affcli.data.tuples import Rollouts
from affcli.errors import InputError
from affcli.execution import ExecuteConfig, expected_outcome, source_rows
from affcli.pick import candidates

T = 5


def _grasp_like() -> Rollouts:
    """Two agents (ur10 lifts everything, baxter only the small box) on a small and a large box, two
    rollouts each; the large box is held out."""
    agent = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    obj = np.array([0, 0, 1, 1, 0, 0, 1, 1])
    outcome = np.array([1, 1, 1, 1, 1, 1, 0, 0])  # 1 lifted
    manifest = {"objects": [{"name": "small", "split": "train"}, {"name": "large", "split": "test"}], "tuple_by": ["object", "outcome"],
                "outcomes": ["not_lifted", "lifted"], "actions": ["grasp"]}
    n = len(agent)
    return Rollouts("mem", manifest, ["ur10", "baxter"], agent, np.zeros(n, np.int64), obj, outcome,
                    np.zeros((n, T, 3), np.float32), np.zeros((n, 4, 4), np.float32),
                    {"ur10": np.zeros((n, T, 2), np.float32), "baxter": np.zeros((n, T, 2), np.float32)})


def test_the_expected_outcome_is_the_requested_one_where_the_agent_can_cause_it():
    ro = _grasp_like()
    assert expected_outcome(ro, 2, "baxter") == ("not_lifted", 1.0)  # ur10 lifted the large box; baxter cannot
    assert expected_outcome(ro, 0, "baxter") == ("lifted", 1.0)  # both lift the small one
    assert expected_outcome(ro, 6, "ur10") == ("lifted", 1.0)  # baxter failed; the ur10 never fails there


def test_queries_are_the_held_out_rows_of_the_source():
    ro = _grasp_like()
    assert source_rows(ro, ExecuteConfig("ck", "baxter", "ur10")).tolist() == [2, 3]
    assert source_rows(ro, ExecuteConfig("ck", "baxter", "effect")).tolist() == [2, 3, 6, 7]
    # a run trained on no object at all of the store: everything is unseen
    assert source_rows(ro, ExecuteConfig("ck", "baxter", "ur10"), trained_objects=[]).tolist() == [0, 1, 2, 3]
    assert source_rows(ro, ExecuteConfig("ck", "baxter", "effect", limit=2)).tolist() == [2, 7]
    with pytest.raises(InputError, match="not a held-out rollout of ur10"):
        source_rows(ro, ExecuteConfig("ck", "baxter", "ur10", index=0))


def test_pick_candidates_are_one_training_action_per_tuple_and_action():
    ro = _grasp_like()
    assert candidates(ro, "baxter").tolist() == [4]  # baxter's training tuple (small, lifted), its first row
    assert candidates(ro, "ur10").tolist() == [0]
    # a store whose tuples are single rollouts (move: every target its own tuple): each training
    # rollout of the agent is a candidate, not one per object
    ro.manifest["tuple_by"] = ["rollout"]
    assert candidates(ro, "ur10").tolist() == [0, 1] and candidates(ro, "baxter").tolist() == [4, 5]
