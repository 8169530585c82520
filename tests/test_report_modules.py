"""affcli.report's layout: the general pipeline holds no scenario branches, each scenario's report
module is found through the registry, and the scenario hooks and common tables work on small inputs
(no training: the whole pipeline runs in test_eval_report.py)."""

import ast
from pathlib import Path
from types import SimpleNamespace

import pytest

import affcli.report as report
from affcli.errors import InputError
from affcli.model.kinds import BLENDED
from affcli.report import scenarios
from affcli.report.context import Section
from affcli.report.markdown import baseline_md, claims_md
from affcli.sim.scenarios import SCENARIOS

GENERAL = ("__init__.py", "plan.py", "runs.py", "markdown.py", "context.py", "pipeline.py")
REPORT_DIR = Path(report.__file__).parent


def test_the_public_api_is_where_callers_find_it():
    for name in ("ReportPlan", "build_report", "BASELINES", "command_line", "SCENARIOS"):
        assert hasattr(report, name)
    assert report.SCENARIOS == SCENARIOS


def test_the_general_modules_never_name_a_scenario():
    for name in GENERAL:
        tree = ast.parse((REPORT_DIR / name).read_text())
        strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
        assert not strings & set(SCENARIOS), (name, strings & set(SCENARIOS))


def test_only_runs_imports_training_and_nothing_reads_meta_json():
    for path in REPORT_DIR.rglob("*.py"):
        text = path.read_text()
        assert "meta.json" not in text, path
        if path.name != "runs.py":
            assert "affcli.train" not in text and "affcli.selection" not in text, path
    runs = (REPORT_DIR / "runs.py").read_text()  # it trains (and chooses each run's best) through one call
    assert "from affcli.selection import select_executed, train_and_select" in runs and "from affcli.train import TrainRun" in runs


def test_every_scenario_has_a_report_module():
    for name in SCENARIOS:
        s = scenarios.get(name)
        assert s.module.__name__ == f"affcli.report.scenarios.{name}"
        assert isinstance(s.has_transfer_table, bool) and isinstance(s.paper_groups, dict)
    assert [n for n in SCENARIOS if scenarios.get(n).has_transfer_table] == ["roll"]
    assert set(scenarios.get("insert").paper_groups) == {"all"}
    assert set(scenarios.get("grasp").paper_groups) == {"outcome=lifted", "outcome=not_lifted"}
    with pytest.raises(InputError, match="unknown scenario"):
        scenarios.get("bowling")


def test_a_scenario_without_content_returns_nothing():
    s = scenarios.ReportScenario("empty", SimpleNamespace())
    assert (s.claims(None), s.sections(None), s.baseline_notes(None), s.paper_groups, s.has_transfer_table) == ([], [], [], {}, False)
    assert s.held_out(None) == "per-row split"


def test_no_transfer_is_named_only_where_there_is_a_transfer_table():
    for name in SCENARIOS:
        plan = report.ReportPlan(name, seeds=1, transfer=False).validate()
        assert ("--no-transfer" in report.command_line(plan)) == (name == "roll")
    assert report.command_line(report.ReportPlan("roll").validate()) == "affcli report roll --seeds 3"


def test_no_execution_is_named_in_every_scenario():
    for name in SCENARIOS:
        plan = report.ReportPlan(name, seeds=1, execution=False).validate()
        assert report.command_line(plan) == f"affcli report {name} --seeds 1 --no-execution"


def _ctx(manifest=None, ours=None):
    plan = report.ReportPlan("move").validate()
    return SimpleNamespace(plan=plan, manifest=manifest or {}, ours=ours)


def test_move_held_out_rule_comes_from_the_dataset_config():
    move = scenarios.get("move")
    assert move.held_out(_ctx({"config": {"targets": {"holdout_every": 5}}})) == "per-row split (move: every 5th target)"
    assert move.held_out(_ctx({"config": {"targets": {"holdout_every": 3}}})) == "per-row split (move: every 3rd target)"
    assert move.held_out(_ctx({"config": {"targets": {"holdout_every": 0}}})) == "per-row split (move: no target held out)"
    assert move.held_out(_ctx({})) == "per-row split (move: every 5th target)"  # the shipped move.toml


def test_move_imitation_section_compares_every_seed_with_retrieval():
    from affcli.report.scenarios.move import imitation_markdown

    def table(push: float, strike: float) -> list[dict]:
        rows = [("all non-rollable", push), ("all rollable", strike), ("all", (push + strike) / 2)]
        return [{"object": n, "success_rate": v, "refused": 1, "n": 200} for n, v in rows]

    section = imitation_markdown([table(0.9, 0.9), table(0.95, 0.92)], table(0.8, 0.7), Path("demos.zarr"))
    assert section.data["imitation"]["all rollable"] == {"ours": [0.9, 0.92], "refused": [1, 1], "nearest": 0.7}
    [(claim, holds, numbers)] = section.claims
    assert holds and "all rollable: 91 % (nearest 70 %)" in numbers
    assert any(line.startswith("| all rollable | 91.0 ± 1.0 % | 90 %, 92 % | 1, 1 | – | 70 % |") for line in section.lines)
    # with the seeds' ensemble beside them
    section = imitation_markdown([table(0.9, 0.9), table(0.95, 0.92)], table(0.8, 0.7), Path("demos.zarr"), table(0.97, 0.96))
    assert section.data["imitation"]["all rollable"]["ensemble"] == 0.96
    assert any(line.startswith("| all rollable | 91.0 ± 1.0 % | 90 %, 92 % | 1, 1 | 96 % (1) | 70 % |") for line in section.lines)
    [(_, holds, _)] = imitation_markdown([table(0.9, 0.5)], table(0.8, 0.7), Path("d")).claims
    assert not holds  # strikes below 90 %
    [(_, holds, _)] = imitation_markdown([table(0.95, 0.95)], table(0.99, 0.99), Path("d")).claims
    assert not holds  # above 90 % but below retrieval


def _cell(v):
    return {"mean": v, "n": 4}


def test_insert_and_grasp_claims_from_the_tables():
    ours = {"all": {"object+effect+ur10": {c: _cell(1.0) for c in ("object", "effect", "ur10")},
                    "object+effect": {"object": _cell(1.0), "effect": _cell(1.0), "ur10": _cell(2.0)},
                    "object+ur10": {"object": _cell(1.0), "effect": _cell(3.0), "ur10": _cell(1.0)},
                    "object": {"object": _cell(1.0), "effect": _cell(5.0), "ur10": _cell(3.0)},
                    "effect": {"object": _cell(2.0), "effect": _cell(1.0), "ur10": _cell(3.0)},
                    "ur10": {"object": _cell(2.0), "effect": _cell(4.0), "ur10": _cell(1.0)}}}
    found = scenarios.get("insert").claims(_ctx(ours=ours))
    assert [ok for _, ok, _ in found] == [True, True]  # effect: worst single 5 ≤ 2 × 3; ur10: 3 ≤ 2 × 2
    assert "worst single channel `object`" in found[0][2]
    notes = scenarios.get("insert").baseline_notes(None)
    assert notes[1] == "The paper's Table IV (insert, its own data):" and len(notes) == 5 + 5
    grasp = {"all": {"baxter": {"effect": _cell(0.3)}, "object+baxter": {"effect": _cell(0.005)},
                     "object+ur10": {"effect": _cell(0.004)}, "ur10": {"effect": _cell(0.02)}},
             "outcome=not_lifted": {"object": {"effect": _cell(0.01)}, "object+baxter": {"effect": _cell(0.002)}}}
    assert [ok for _, ok, _ in scenarios.get("grasp").claims(_ctx(ours=grasp))] == [True, True, True]
    assert scenarios.get("roll").claims(_ctx(ours=grasp)) == [] and scenarios.get("move").claims(_ctx(ours=grasp)) == []


def test_baseline_table_places_notes_before_the_comparison():
    gen = {BLENDED: {"effect": {"mean": 1.0, "std": 0.1}}, "knn": {"effect": {"mean": 2.0}}}
    lines = baseline_md(gen, ["effect"], {"effect": "N"}, ["", "NOTE"])
    assert lines[:4] == ["| model | effect (N) |", "|---|---|", "| blended-cnmp | 1 ± 0.1 |", "| knn | 2 |"]
    assert lines[4:6] == ["", "NOTE"] and lines[6] == "" and "×2.00 ours (ours lower)" in lines[7]
    assert claims_md([]) == []
    assert claims_md([("c", False, "n")]) == ["## The paper's qualitative claims", "", "- ✗ c: n", ""]
