"""The table of scripts/new_agent.sh: a robot added to a trained model (transfer --new-agent) against
retraining everything, from the eval JSONs it wrote.

    .venv/bin/python scripts/new_agent_table.py docs/results/new-agent
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from affcli.io import atomic_write_text

FULL_STEPS, NEW_STEPS = 4000, 1000


def gen(folder: Path, name: str) -> dict[str, float]:
    return json.loads((folder / f"eval-{name}.json").read_text())["generation"]["all"]


def without(folder: Path, name: str, channel: str, absent: str) -> float:
    """The generation error of `channel` over the configurations that give neither it nor `absent`
    (the queries a model without `absent` answers too)."""
    table = json.loads((folder / f"eval-{name}.json").read_text())["groups"]["all"]
    vals = [row[channel]["mean"] for cfg, row in table.items() if channel in row and not {channel, absent} & set(cfg.split("+"))]
    return sum(vals) / len(vals)


def from_agent(folder: Path, name: str) -> float:
    """The UR10's generation error over the configurations that give Baxter's action but not the UR10's."""
    table = json.loads((folder / f"eval-{name}.json").read_text())["groups"]["all"]
    vals = [row["ur10"]["mean"] for cfg, row in table.items() if "baxter" in cfg.split("+") and "ur10" not in cfg.split("+")]
    return sum(vals) / len(vals)


def main() -> None:
    folder = Path(sys.argv[1])
    full, parent = gen(folder, "full"), gen(folder, "parent")
    seconds = {p.stem.removeprefix("time-"): json.loads(p.read_text())["seconds"] for p in folder.glob("time-*.json")}
    lines = ["# A robot joins a trained model: transfer --new-agent against retraining everything", "",
             "Regenerate with `bash scripts/new_agent.sh` (then this table: `.venv/bin/python scripts/new_agent_table.py docs/results/new-agent`).", "",
             "grasp, held-out objects (cuboid_36, cuboid_100), 5 observation points, 5 draws; generation error (rad) = the mean RMS "
             "over the input configurations that do not give the channel. Full retraining: the report's run "
             f"(UR10 + Baxter, {FULL_STEPS} steps). Parent: UR10 only, {FULL_STEPS} steps. Newcomer: Baxter, "
             f"{NEW_STEPS} steps of transfer on k of its rollouts per training object.", "",
             "ur10 without baxter: its generation error over the configurations that give neither the UR10 nor Baxter "
             "(what the parent answers too); from baxter: given Baxter's action (and the object or effect).", "",
             "| model | Baxter's rollouts | steps | baxter (rad) | ÷ full retraining | ur10 without baxter (rad) | ÷ parent | ur10 from baxter (rad) | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|",
             f"| full retraining | 120 | {FULL_STEPS} | {full['baxter']:.4f} | 1.00 | {without(folder, 'full', 'ur10', 'baxter'):.4f} | "
             f"{without(folder, 'full', 'ur10', 'baxter') / parent['ur10']:.2f} | {from_agent(folder, 'full'):.4f} | – |",
             f"| parent (UR10 only) | 0 | {FULL_STEPS} | – | – | {parent['ur10']:.4f} | 1.00 | – | – |"]
    for name, k, shared in [("frozen-8", 8, "frozen"), ("frozen-4", 4, "frozen"), ("frozen-2", 2, "frozen"),
                            ("frozen-1", 1, "frozen"), ("frozen-joint-1", 1, "frozen, the UR10's rollouts in the demo store"),
                            ("finetune-8", 8, "fine-tuned, replay 0.5"), ("finetune-1", 1, "fine-tuned, replay 0.5")]:
        if not (folder / f"eval-{name}.json").exists():
            continue
        g = gen(folder, name)
        u = without(folder, name, "ur10", "baxter")
        wall = f"{seconds[name]:.0f}" if name in seconds else "–"
        lines.append(f"| + baxter, shared space {shared} | {12 * k} | {NEW_STEPS} | {g['baxter']:.4f} | {g['baxter'] / full['baxter']:.2f} | "
                     f"{u:.4f} | {u / parent['ur10']:.2f} | {from_agent(folder, name):.4f} | {wall} |")
    if (folder / "eval-panda.json").exists():
        p, old = gen(folder, "panda"), gen(folder, "panda-old")
        lines += ["", "**The Panda joins the default grasp model** (UR10 + Baxter, the report's run; fine-tuned with replay, "
                  f"{NEW_STEPS} steps on its 120 rollouts of the training objects): held-out generation error panda "
                  f"{p['panda']:.4f} rad; on the default store's held-out tuples, the old agents' "
                  f"generation error is ur10 {old['ur10']:.4f} rad (before: {full['ur10']:.4f}), baxter {old['baxter']:.4f} rad (before: {full['baxter']:.4f})."]
    if (folder / "panda-execute").is_dir():
        lines += ["", "**Executed: the Panda's grasps of the held-out boxes** (the three robots' store; the run panda3 below):", "",
                  "| generated ← given | outcome right | per object (expected outcome) | effect RMS, median | feasibility said right |",
                  "|---|---|---|---|---|", *executions(folder / "panda-execute")]
    if (folder / "eval-full3.json").exists():
        lines += panda_against_full(folder, seconds)
    if (folder / "eval-roll-panda.json").exists():
        lines += roll_panda(folder)
    atomic_write_text(folder / "table.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


def panda_against_full(folder: Path, seconds: dict[str, float]) -> list[str]:
    """The Panda joining the default grasp model (k of its rollouts per training object, with the
    UR10's and Baxter's) against retraining everything on the three robots' store."""
    full = gen(folder, "full3")
    lines = ["", "**The Panda against retraining everything** (grasp, the three robots' store; held-out cuboid_36 and "
             f"cuboid_100; full retraining {FULL_STEPS} steps on all of it; the Panda joins the report's grasp model "
             f"(UR10 + Baxter) with {NEW_STEPS} steps on k of its rollouts per training object and every training rollout "
             "of the other two). ur10 / baxter: generation error over the configurations that give neither that agent nor "
             "the Panda (what the parent answers too); the parent's own: "
             f"ur10 {without(folder, 'full', 'ur10', 'panda'):.4f}, baxter {without(folder, 'full', 'baxter', 'panda'):.4f} rad "
             "(on the default store's held-out tuples).", "",
             "| model | Panda's rollouts | steps | panda (rad) | ÷ full retraining | ur10 (rad) | baxter (rad) | wall (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for name, label, n, steps in [("full3", "full retraining", 120, FULL_STEPS), ("panda3", "+ panda, fine-tuned", 120, NEW_STEPS),
                                  ("panda3-4", "+ panda, fine-tuned", 48, NEW_STEPS), ("panda3-2", "+ panda, fine-tuned", 24, NEW_STEPS),
                                  ("panda3-1", "+ panda, fine-tuned", 12, NEW_STEPS)]:
        if not (folder / f"eval-{name}.json").exists():
            continue
        g = gen(folder, name)
        wall = f"{seconds[name]:.0f}" if name in seconds else "–"
        lines.append(f"| {label} | {n} | {steps} | {g['panda']:.4f} | {g['panda'] / full['panda']:.2f} | "
                     f"{without(folder, name, 'ur10', 'panda'):.4f} | {without(folder, name, 'baxter', 'panda'):.4f} | {wall} |")
    return lines


def executions(sub: Path) -> list[str]:
    """One table row per execute run under `sub` (its execution.json): success per object and expected outcome."""
    rows = []
    for path in sorted(sub.glob("*/execution.json")):
        d = json.loads(path.read_text())
        total = next(r for r in d["table"] if r["object"] == "all")
        per = ", ".join(f"{r['object']} ({r['expected']}) {r['success']}/{r['n']}" for r in d["table"] if r["object"] != "all")
        rows.append(f"| {d['agent']} ← {d['given']} | {total['success']}/{total['n']} ({100 * total['success_rate']:.0f} %) | {per} | "
                    f"{1000 * total['effect_rms_median']:.1f} mm | {total['feasibility_right']}/{total['judged']} |")
    return rows


def roll_panda(folder: Path) -> list[str]:
    """The Panda joining the report's roll model: its held-out error on the objects it never acted on,
    the old agents' before and after, and its generated pushes executed."""
    new, before, after = gen(folder, "roll-panda"), gen(folder, "roll-parent"), gen(folder, "roll-panda-old")
    lines = ["", f"**roll: the Panda joins the report's roll model** (KUKA + UR10; fine-tuned, {NEW_STEPS} steps; the Panda's "
             "rollouts of the cuboid, the upright cylinder, the cylinder lying along the push and the sphere, with every "
             "training rollout of the others). Its held-out generation error on the objects it never acted on (the lying "
             f"cylinders across and oblique to the push, the cone): panda {new['panda']:.4f} rad. On the default store's held-out "
             f"cone, the old agents': kuka {after['kuka']:.4f} rad (before {before['kuka']:.4f}), ur10 {after['ur10']:.4f} rad "
             f"(before {before['ur10']:.4f}), effect {after['effect']:.4f} m (before {before['effect']:.4f}).", "",
             "| generated ← given | outcome right | per object (expected outcome) | effect RMS, median | feasibility said right |",
             "|---|---|---|---|---|", *executions(folder / "roll-panda-execute")]
    return lines


if __name__ == "__main__":
    main()
