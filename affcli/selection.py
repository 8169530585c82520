"""Choosing a run's `best` checkpoint by executing it (TrainConfig.select = "executed"; docs/model.md,
"Choosing the checkpoint by executing it").

The validation error ranks checkpoints by their RMS over every time point; move's end task, a strike
that lands within 3 cm of a 30 cm roll, hinges on the stroke's speed to 2-3 %, which that RMS barely
sees. So the last quarter of such a run keeps a candidate checkpoint per evaluation (train.fit:
cand-STEP), and after training each candidate imitates the run's validation rows (robot rollouts of
the training objects, never trained on): given the object image and the rollout's final
displacement, its xArm action is executed in simulation from the rollout's start state and counts
when the object ends within 3 cm of where the recording's did (imitate's query and its success).
The candidate with the most successes becomes `best` (the lower validation error breaks a tie); the
scores are written to selection.json and the candidates are deleted. Killed before that, the run's
`best` is the lowest-error one, and the next `affcli train --resume` (or `affcli report`) selects.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np

from affcli import checkpoint
from affcli.io import atomic_write_text
from affcli.train import TrainRun, default_run_dir, train

SELECTION_FILE = "selection.json"


def candidates(run_dir: Path) -> list[Path]:
    """The run's complete candidate checkpoints (cand-STEP), by step."""
    return sorted(p.parent for p in Path(run_dir).glob(f"{checkpoint.CANDIDATE_PREFIX}*/meta.json"))


def validation_demos(store: Path, rows: np.ndarray) -> tuple[list, dict]:
    """The store rows (robot rollouts of `move`) as imitation demos, and the store's scenario config."""
    from affcli.imitation import load_demos

    demos, cfg = load_demos(store)
    return [demos[int(r)] for r in rows], cfg


def executed_successes(ckpt: Path, demos: list, cfg: dict) -> list[bool]:
    """For each demo (validation_demos), whether the checkpoint's action, generated from its object
    image and final displacement and executed from its start state, brings the object within
    imitate's threshold of the recorded final position (a refused action fails)."""
    from affcli.imitation import demo_given, generate, load_predictor
    from affcli.imitation.config import ImitateConfig
    from affcli.imitation.execute import execute_all
    from affcli.imitation.generate import joint_limits

    ic = ImitateConfig()  # imitate's defaults: the final displacement only, 3 cm, the model's duration
    predictor = load_predictor(ckpt)
    gens = generate(predictor, [demo_given(d, ic.effect_points) for d in demos], cfg, limits=joint_limits(),
                    duration=ic.duration)
    results, _ = execute_all(demos, gens, execute=True, force=ic.force, threshold=ic.threshold)
    return [bool(r.success) for r in results]


def select_executed(run_dir: Path) -> dict | None:
    """Score every candidate of the run (and its current `best`) on its validation rows, make the
    winner `best`, write selection.json and delete the candidates; returns what selection.json holds
    (None when the run has no candidates: it selects by error, or has selected already)."""
    from affcli.data.sources import source_rows
    from affcli.data.tuples import load_rollouts

    run_dir = Path(run_dir)
    cands = candidates(run_dir)
    if not cands:
        return None
    pool = {p: checkpoint.load_record(p) for p in cands}
    best = run_dir / checkpoint.BEST
    if (best / "meta.json").is_file():
        rec = checkpoint.load_record(best)
        if rec.step not in {r.step for r in pool.values()}:
            pool[best] = rec  # the lowest-error checkpoint, from before the candidates began
    val = pool[cands[-1]].eval_sets["val"]
    demos, cfg = validation_demos(Path(val.path), source_rows(val, load_rollouts(val.path)))
    scored = []
    for path, rec in pool.items():
        ok = executed_successes(path, demos, cfg)
        scored.append({"checkpoint": path.name, "step": rec.step, "val_score": rec.val_score, "successes": int(sum(ok)),
                       "of": len(ok)})
    # the most successes; of those the lowest validation error (a checkpoint without one: last), then the later step
    err = [math.inf if c["val_score"] is None else c["val_score"] for c in scored]
    win = max(range(len(scored)), key=lambda i: (scored[i]["successes"], -err[i], scored[i]["step"]))
    chosen = list(pool)[win]
    if chosen.name != checkpoint.BEST:
        checkpoint.promote(run_dir, chosen)
    out = {"select": "executed", "query": "object image + final displacement -> xarm7, executed (imitate's)",
           "rows": "validation", "chosen_step": scored[win]["step"], "candidates": scored}
    atomic_write_text(run_dir / SELECTION_FILE, json.dumps(out, indent=1) + "\n")
    for path in cands:  # after `best` and selection.json are in place: a kill before this selects again
        shutil.rmtree(path, ignore_errors=True)
    return out


def train_and_select(run: TrainRun, progress: bool = True, steps_override: int | None = None) -> Path | None:
    """train.train, then, for a run whose record says select = "executed", the selection above
    (rank 0 only; the other ranks of a data-parallel run return None). Returns the final checkpoint."""
    last = train(run, progress, steps_override)
    if last is None or checkpoint.load_record(last).train.select != "executed":
        return last
    out = Path(run.out) if run.out is not None else default_run_dir(run.dataset)
    n = len(candidates(out))
    if n and progress:
        print(f"affcli: choosing {out}/best among {n} checkpoints by executing move's imitation of its "
              "validation rows", file=sys.stderr)
    done = select_executed(out)
    if done is not None and progress:
        c = next(c for c in done["candidates"] if c["step"] == done["chosen_step"])
        print(f"affcli: best = step {c['step']} ({c['successes']} of {c['of']} validation rows reached; "
              f"{out / SELECTION_FILE})", file=sys.stderr)
    return last
