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
    atomic_write_text(folder / "table.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
