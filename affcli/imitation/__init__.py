"""Effect-based direct imitation (paper §IV-D), executed and scored in simulation.

An experimenter moved an object (a `move --demos` store). The model is given the object's depth image
and the effect, by default only the final displacement at t = 1 as in the paper, and generates the
xArm 7's action (mean and std, normalised time). With execution, the demo's start state is rebuilt
exactly, the generated joint trajectory is played on the simulated xArm 7 with position control, and
the object's real final position is compared with the demonstrated one.

    config    ImitateConfig and `validate`, every check on the arguments
    demos     a demo store's rows (`Demo`, `load_demos`)
    generate  the model side: checkpoint, query, action, joint limits, playback duration
    retrieve  the retrieval baseline: the nearest recorded training rollout's action instead
    execute   the simulator side: start state, playback, scoring
    summary   the outcome, notes, tables, imitation.md/json, CSV for a real xArm, video

`imitate(ImitateConfig)` runs one command through the three stages (the library form of
`affcli imitate`).
"""

from __future__ import annotations

import time
from pathlib import Path

from affcli.errors import InputError
from affcli.imitation.config import ImitateConfig, validate
from affcli.imitation.demos import Demo, load_demos, select
from affcli.imitation.execute import Execution, PoseTrace, Result, execute_all, rolled_threshold, run_execution, score
from affcli.imitation.generate import (AGENT, REST_FRACTION, Clip, Generated, check_compatible, clip_to_limits, default_checkpoint,
                                       demo_given, describe_given, effect_observation, generate, joint_limits, load_predictor,
                                       playback_duration)
from affcli.imitation.summary import (CLASSES, XARM_MAX_SPEED, Outcome, export_csv, notes, peak_speed, rows_markdown, summarize,
                                      table_markdown, write_outputs, write_video)

__all__ = [
    "AGENT", "CLASSES", "REST_FRACTION", "ROLLED", "XARM_MAX_SPEED", "Clip", "Demo", "Execution", "Generated", "ImitateConfig",
    "Outcome", "PoseTrace", "Result", "check_compatible", "clip_to_limits", "default_checkpoint", "demo_given", "describe_given",
    "effect_observation", "execute_all", "export_csv", "generate", "imitate", "joint_limits", "load_demos", "load_predictor",
    "notes", "peak_speed", "playback_duration", "rolled_threshold", "rows_markdown", "run_execution", "score", "select",
    "summarize", "table_markdown", "validate", "write_outputs", "write_video",
]


def __getattr__(name: str):
    if name == "ROLLED":  # m, `roll`'s [motion] rolled_threshold, read on first use (see execute.rolled_threshold)
        return rolled_threshold()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def imitate(ic: ImitateConfig, progress=None) -> Outcome:
    """Run one imitation command (library form of `affcli imitate`); raises AffcliError on bad input.
    `progress(done, total)` is called after each executed query."""
    t0 = time.perf_counter()
    validate(ic)  # before anything slow: a typo fails at once
    import torch

    torch.manual_seed(ic.seed)
    if ic.nearest_rollout is not None:  # the retrieval baseline: no model
        from affcli.imitation.retrieve import retrieve

        demos, cfg = load_demos(ic.demo)
        chosen = select(demos, ic.index, ic.all, ic.demo)
        gens = retrieve(ic.nearest_rollout, chosen, cfg)
        source, given = f"nearest training rollout of {ic.nearest_rollout}", "object + final displacement (retrieval)"
        return _finish(ic, chosen, gens, source, given, t0, progress)
    predictor = load_predictor(ic.checkpoint)
    if ic.demo is not None:
        demos, cfg = load_demos(ic.demo)  # cfg: the scenario config the demos were collected with
        check_compatible(predictor, cfg)
        chosen = select(demos, ic.index, ic.all, ic.demo)
        givens = [demo_given(d, ic.effect_points) for d in chosen]
        given = describe_given(ic.effect_points)
    else:
        from affcli.query import given_from_files
        from affcli.sim.scenarios import load_config

        chosen = [None]
        givens = [given_from_files(predictor, ic.object_path, ic.effect_path, {})]
        cfg = load_config("move")  # the playback duration needs the scenario's timing
        given = f"object image {ic.object_path} + effect {ic.effect_path}"
    # the limits are looked up here, so that a caller (a test) can narrow them through this module
    gens = generate(predictor, givens, cfg, limits=joint_limits(), duration=ic.duration, weights=ic.weights)
    single = len(chosen) == 1 and not ic.all
    if single and ic.executes and gens[0].refuse and not ic.force:
        g = gens[0]
        miss = ("the model cannot tell whether its mean causes the effect" if g.feasible is None else
                f"the model predicts its mean misses the effect (distance {g.feasibility_distance:.3g} normalised)")
        raise InputError(f"the generated {AGENT} action is ambiguous (mean std {g.mean_std_norm:.3g} normalised > "
                         f"threshold {g.threshold:.3g}) and {miss}: more than one action fits this effect; not executing "
                         "it (--force executes it anyway, --no-execute only generates it)")
    return _finish(ic, chosen, gens, str(predictor.path), given, t0, progress)


def _finish(ic: ImitateConfig, chosen: list, gens: list, source: str, given: str, t0: float, progress) -> Outcome:
    """Execute and score the actions, and write what the command reports."""
    single = len(chosen) == 1 and not ic.all
    results, executions = execute_all(chosen, gens, execute=ic.executes, force=ic.force, threshold=ic.threshold,
                                      trace=ic.video is not None, progress=progress)
    out = Outcome(results, source, given, ic.threshold, 0.0, generated=gens[0] if single else None)
    out.notes += notes(results, len(gens[0].mean), single)
    if ic.all:
        out.table = summarize(results, ic.threshold)
    if ic.video is not None:
        out.written += write_video(ic.video, chosen[0], executions[0], results[0], ic.video_fps)
    out.wall_s = time.perf_counter() - t0
    if ic.out is not None:
        out.written += write_outputs(Path(ic.out), out, ic)
    return out
