"""The structure docs/architecture.md describes holds in the code: the layers import downwards only,
only the run-record module reads meta.json, and the pieces the paper's algorithm rests on (the blend,
channel dropping, the Gaussian NLL, the run record) behave as documented."""

import ast
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from affcli.errors import AffcliError, InputError
from affcli.model.blend import agent_columns, blend_weights, drop_channels
from affcli.model.cnmp import gaussian_nll

from conftest import tiny_record

PKG = Path(__file__).resolve().parents[1] / "affcli"

# docs/architecture.md, "Layers": a unit may import itself and the units of lower layers only.
LAYERS = [
    {"errors"},
    {"affcli", "io", "lock", "paper", "threads", "ray_cluster", "distributed"},
    {"model"},
    {"data", "sim"},
    {"run_record"},
    {"checkpoint"},
    {"ensemble"},
    {"evaluation", "query"},
    {"analysis", "collect", "recordings", "train", "pick", "make_ensemble"},
    {"transfer", "imitation"},
    {"execution", "selection"},
    {"report"},
    {"cli"},
    {"__main__"},
]
RANK = {unit: k for k, layer in enumerate(LAYERS) for unit in layer}


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "affcli"


def _modules():
    for path in sorted(PKG.rglob("*.py")):
        name = ".".join(path.relative_to(PKG.parent).with_suffix("").parts).removesuffix(".__init__")
        yield name, path, ast.parse(path.read_text())


def _imports(tree) -> set[str]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "affcli":
            out |= {f"affcli.{a.name}" for a in node.names} if node.module == "affcli" else {node.module}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "affcli"}
    return out


def test_every_unit_has_a_layer():
    units = {_unit(name) for name, _, _ in _modules()}
    assert units <= set(RANK), f"units without a layer in docs/architecture.md: {sorted(units - set(RANK))}"


def test_imports_go_down_the_layers_only():
    upward = []
    for name, _, tree in _modules():
        u = _unit(name)
        for target in _imports(tree):
            t = _unit(target)
            if t == "__version__":
                t = "affcli"
            if t != u and RANK.get(t, -1) >= RANK[u]:
                upward.append(f"{name} imports {target} (layer {RANK.get(t)} ≥ {RANK[u]})")
    assert not upward, "\n".join(upward)


def _reads_meta_json(tree) -> bool:
    """A call that reads a file (open, read_text, read_bytes, json.load) with "meta.json" in it."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if name in ("open", "read_text", "read_bytes", "load", "loads") and any(
                    isinstance(c, ast.Constant) and c.value == "meta.json" for c in ast.walk(node)):
                return True
    return False


def test_only_the_run_record_reads_meta_json():
    readers = [name for name, _, tree in _modules() if _reads_meta_json(tree) and name != "affcli.run_record"]
    assert not readers, readers
    assert _reads_meta_json(ast.parse('json.loads((folder / "meta.json").read_text())'))  # the check sees a reader
    # the model kinds are named in one place
    literal = {name for name, path, _ in _modules() if '"blended-cnmp"' in path.read_text()}
    assert literal <= {"affcli.model.kinds", "affcli.paper", "affcli.cli.train"}, literal


# -- the blend -----------------------------------------------------------------------------------------
NAMES = ["object", "effect", "ur10", "baxter"]
AGENTS = agent_columns(NAMES)


def test_agent_columns():
    assert AGENTS.tolist() == [False, False, True, True]


def test_equal_blend_weights_are_the_papers_two_levels():
    given = np.array([[1, 1, 1, 1], [1, 0, 0, 0], [0, 1, 1, 0], [0, 0, 1, 1], [1, 0, 1, 1]], bool)
    w = blend_weights(given, AGENTS)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=1e-6)
    assert (w[~given] == 0).all()
    # three groups (object, effect, action), the two agents share the action group's third
    np.testing.assert_allclose(w[0], [1 / 3, 1 / 3, 1 / 6, 1 / 6], rtol=1e-6)
    np.testing.assert_allclose(w[1], [1, 0, 0, 0])
    np.testing.assert_allclose(w[2], [0, 0.5, 0.5, 0], rtol=1e-6)
    np.testing.assert_allclose(w[3], [0, 0, 0.5, 0.5], rtol=1e-6)
    np.testing.assert_allclose(w[4], [0.5, 0, 0.25, 0.25], rtol=1e-6)


def test_random_blend_weights_are_convex_within_and_across_groups():
    rng = np.random.default_rng(0)
    given = rng.random((200, 4)) < 0.6
    given[~given.any(axis=1), 0] = True
    raw = rng.random((200, 4)) + 1e-3
    w = blend_weights(given, AGENTS, raw)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=1e-5)
    assert (w >= 0).all() and (w[~given] == 0).all()
    both = given[:, 2] & given[:, 3]  # within the action group the agents split by their raw numbers
    np.testing.assert_allclose(w[both, 2] / w[both, 3], raw[both, 2] / raw[both, 3], rtol=1e-4)
    with pytest.raises(InputError):
        blend_weights(np.zeros((1, 4), bool), AGENTS)


def test_channel_dropping_keeps_a_present_channel_and_every_subset_occurs():
    rng = np.random.default_rng(1)
    present = np.ones((4000, 4), bool)
    present[:, 3] = np.arange(4000) % 2 == 0  # half the tuples have no baxter rollout
    keep = drop_channels(present, 0.5, rng)
    assert keep.any(axis=1).all() and not (keep & ~present).any()
    subsets = {tuple(row) for row in keep[present[:, 3]]}
    assert len(subsets) == 15  # every non-empty subset of four channels


# -- the loss ------------------------------------------------------------------------------------------
def test_gaussian_nll_is_the_normal_log_density():
    y, mean, std = torch.tensor([[0.3, -1.0]]), torch.tensor([[0.0, 0.5]]), torch.tensor([[0.5, 2.0]])
    expected = -torch.distributions.Normal(mean, std).log_prob(y).mean(dim=1)
    torch.testing.assert_close(gaussian_nll(y, mean, std), expected)


def test_beta_nll_weights_each_point_by_its_std_but_keeps_the_minimiser():
    y, mean, std = torch.zeros(1, 2), torch.tensor([[1.0, 1.0]]), torch.tensor([[0.5, 2.0]])
    plain = 0.5 * math.log(2 * math.pi) + torch.log(std) + 0.5 * ((y - mean) / std) ** 2
    torch.testing.assert_close(gaussian_nll(y, mean, std, beta=0.5), (plain * std).mean(dim=1))
    # the gradient on the mean still vanishes at mean = y
    m = torch.zeros(1, 2, requires_grad=True)
    gaussian_nll(y, m, std, beta=0.5).sum().backward()
    assert torch.all(m.grad == 0)


# -- the run record ------------------------------------------------------------------------------------
def test_run_record_round_trips_through_json():
    from affcli.run_record import RunRecord

    rec = tiny_record()
    text = json.dumps(rec.to_json(), sort_keys=True)
    again = RunRecord.from_json(json.loads(text))
    assert json.dumps(again.to_json(), sort_keys=True) == text
    assert again.label == "blended-cnmp" and again.trainable and again.eval_sets["test"].rows == "test"


def test_old_and_new_records_load_newer_and_malformed_ones_are_refused():
    from affcli.run_record import RunRecord

    old = tiny_record().to_json()
    del old["schema_version"]  # checkpoints written before the record had a version
    assert RunRecord.from_json(old, "old").step == 0
    for change, message in (({"schema_version": 99}, "schema version 99"), ({"step": "fifty"}, "step"),
                            ({"typo_key": 1}, "does not know"), ({"sources": []}, "training source"),
                            ({"model": {"latent": "big"}}, "latent")):
        with pytest.raises(AffcliError, match=message):
            RunRecord.from_json({**tiny_record().to_json(), **change}, "ckpt")
