"""`affcli imitate`: effect-based direct imitation of a demo, executed and scored in simulation."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

HELP = ("Generate the xArm 7 action that reproduces a demonstrated effect (object image + final object "
        "displacement), execute it in simulation from the demo's start state, and score it.")


def imitate(
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", "-c", help="Checkpoint or run folder (default: checkpoints/move, else the newest move run)."),
    demo: Optional[Path] = typer.Option(None, "--demo", help="Demo store (`affcli collect move --demos`, e.g. datasets/move-demos.zarr)."),
    index: Optional[int] = typer.Option(None, "--index", "-i", help="The demo to imitate (default 0)."),
    all_: bool = typer.Option(False, "--all", help="Imitate every demo of the store; table per object kind."),
    object_: Optional[Path] = typer.Option(None, "--object", help="Instead of a demo: object depth image (16-bit PNG in mm or .npy in m)."),
    effect: Optional[Path] = typer.Option(None, "--effect", help="With --object: effect observations (.npz with t and y, .npy, .csv)."),
    execute: Optional[bool] = typer.Option(None, "--execute/--no-execute", help="Play the action on the simulated xArm 7 (default: yes for a demo)."),
    force: bool = typer.Option(False, "--force", help="Execute even an action whose predicted std is flagged ambiguous."),
    threshold: float = typer.Option(3.0, "--threshold", help="Success: final object position within this many cm of the demonstrated one."),
    effect_points: int = typer.Option(1, "--effect-points", help="Effect observations given from a demo, ending at t = 1 (1: only the final displacement, as in the paper)."),
    video: Optional[Path] = typer.Option(None, "--video", help="mp4 of the demo and the imitation side by side (+ a PNG still beside it)."),
    video_fps: int = typer.Option(25, "--video-fps", help="Frames per second of the video."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Folder for imitation.json (+ imitation.md with --all; xarm7.npy, xarm7_std.npy for one demo)."),
    export_rate: Optional[float] = typer.Option(None, "--export-rate", help="Also write OUT/xarm7_joints.csv: joint angles (rad) at this rate (Hz) for a real xArm."),
    as_json: bool = typer.Option(False, "--json", help="Print the results as JSON on stdout."),
    seed: int = typer.Option(0, "--seed", min=0, max=2**32 - 1, help="Seed (prediction and physics are deterministic; it seeds torch)."),
    nearest_rollout: Optional[Path] = typer.Option(None, "--nearest-rollout", help="Instead of the model: replay the recorded action of this robot store's training rollout of the same object with the nearest final displacement (the retrieval baseline)."),
    weights: Optional[str] = typer.Option(None, "--weights", help="Blending weights of the object image and the effect in the model's query, e.g. object=0.6,effect=0.4 (default: equal)."),
    duration: str = typer.Option("auto", "--duration", help="Playback duration: model (the one the model predicts; a model trained on a store with real durations), rest (read off when the generated arm comes to rest), auto (model where the checkpoint predicts durations, else rest)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    import json
    import sys

    from affcli.cli.query import parse_weights
    from affcli.imitation import ImitateConfig, imitate as run

    ic = ImitateConfig(checkpoint, demo, index, all_, object_, effect, execute, force, threshold / 100.0,
                       effect_points, video, video_fps, out, export_rate, seed, nearest_rollout, duration,
                       parse_weights(weights))
    outcome = _with_progress(run, ic) if all_ and not quiet else run(ic)
    if checkpoint is None and nearest_rollout is None:
        print(f"affcli: used checkpoint {outcome.checkpoint}", file=sys.stderr)
    if as_json:
        print(json.dumps(outcome.to_json(), indent=1))
        return
    _print(outcome, all_)


def _with_progress(run, ic):
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("imitate"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=Console(stderr=True)) as bar:
        task = bar.add_task("", total=None)
        return run(ic, progress=lambda done, total: bar.update(task, completed=done, total=total))


def _print(outcome, all_: bool) -> None:
    import sys

    from rich.console import Console
    from rich.table import Table

    from affcli.imitation import CLASSES

    # the per-kind table is 10 columns wide: don't let a pipe's default 80 columns wrap it into mush
    console = Console() if sys.stdout.isatty() else Console(width=130)
    if all_:
        table = Table(title=f"imitation, given {outcome.given} (success: within {outcome.threshold * 100:g} cm)")
        for col in ("object", "class", "n", "success", "median", "p90", "max", "behaviour ok", "clipped", "ambiguous / refused"):
            table.add_column(col, justify="left" if col in ("object", "class") else "right", no_wrap=True)
        cm = lambda v: "–" if v is None else f"{v:.1f} cm"  # noqa: E731
        for t in outcome.table:
            table.add_row(t["object"], t["class"], str(t["n"]), f"{t['success']}/{t['n']} ({100 * t['success_rate']:.0f} %)",
                          cm(t["median_cm"]), cm(t["p90_cm"]), cm(t["max_cm"]), f"{t['behaviour_ok']}/{t['n']}",
                          str(t["clipped"]), f"{t['ambiguous']} / {t['refused']}")
    else:
        r = outcome.results[0]
        table = Table(title=f"imitation, given {outcome.given}")
        table.add_column("")
        table.add_column("")
        if r.index is not None:
            table.add_row("demo", f"{r.index}: {r.object} ({CLASSES[r.kind]}, the robot would {r.kind})")
        table.add_row("xarm7 std", f"{r.mean_std:.4g} rad ({r.mean_std_norm:.3g} normalised; ambiguous above "
                      f"{'–' if r.ambiguity_threshold is None else f'{r.ambiguity_threshold:.3g}'}): "
                      f"{'AMBIGUOUS' if r.ambiguous else 'not ambiguous'}")
        if r.feasible is not None:
            table.add_row("predicted", "its action causes the demo's effect" if r.feasible
                          else "its action MISSES the demo's effect (the feasibility check)")
        table.add_row("playback", f"{r.duration:.2f} s")
        if r.executed:
            table.add_row("final error", f"{r.error * 100:.2f} cm → {'success' if r.success else 'miss'} (threshold {outcome.threshold * 100:g} cm)")
            expected = "roll" if r.kind == "strike" else "stay with the hand"
            table.add_row("behaviour", f"{'rolled' if r.rolled else 'did not roll'} ({r.travel_after_contact * 100:.1f} cm after the last contact); "
                          f"expected to {expected}: {'yes' if r.behaviour_ok else 'NO'}")
        else:
            table.add_row("executed", "no (--no-execute)")
    console.print(table)
    for note in outcome.notes:
        print(f"note: {note}")
    for path in outcome.written:
        print(f"wrote {path}")
    print(f"wall time {outcome.wall_s:.1f} s")
